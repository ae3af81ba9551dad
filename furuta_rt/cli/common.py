"""What every command shares: the --config and --set options, loading and
validating a config (a bad one is a usage error, exit 2, naming the key
path, the value and what is allowed, before anything moves), client errors
as messages, strict JSON."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any, Dict, Iterator, Optional, Sequence

import click

from furuta_rt import config as cfgmod
from furuta_rt import outfiles
from furuta_rt.config import layers
from furuta_rt.core import CoreError
from furuta_rt.engine import checks as validate
from furuta_rt.engine.logs import LogError
from furuta_rt.runtime import dirs
from furuta_rt.runtime.client import ClientError
from furuta_rt.runtime.server import ServerError

#: True when this process is the furuta-rt command (its console script or
#: `python -m furuta_rt`: :func:`furuta_rt.cli.entry`), not a caller that
#: runs a command in its own process (click's CliRunner, a notebook): only
#: then may a command leave process-wide signal dispositions changed.
AS_COMMAND = False

HINT = (
    "Hint: fix the file or override it with --set KEY.PATH=VALUE; "
    "`furuta-rt check --config FILE` lists every problem."
)

#: every --config may be given more than once: the files are layered, the
#: later winning, mappings merged key by key (furuta_rt/config/layers.py)
LAYERED: Dict[str, Any] = {"multiple": True, "callback": layers.click_callback}
LAYERED_HELP = " Repeatable: later files win, mappings merged key by key."

config_option = click.option(
    "--config",
    "config_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="YAML config, e.g. configs/paper/fl-fast.yaml." + LAYERED_HELP,
    **LAYERED,
)
set_option = click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="KEY.PATH=VALUE",
    help="Override a config value (repeatable); beats the file.",
)


def hint_for(e: cfgmod.ConfigError) -> str:
    """What to do about a config error: a missing file is not fixed with --set."""
    if e.path == "--config":
        return (
            "Hint: check the path (the shipped configs are configs/paper/*.yaml and "
            "configs/rig/*.yaml in the source tree)."
        )
    if e.source.startswith("--set"):
        return "Hint: fix the --set value; `furuta-rt config show` prints the merged config."
    if isinstance(e, cfgmod.DocumentError):
        return "Hint: fix the file; `furuta-rt check --config FILE` lists every problem."
    return HINT


def load(
    config_path: str, sets: Sequence[str] = (), full: bool = True, purpose: str = "check"
) -> cfgmod.Config:
    """Load and validate a config; a bad one is a usage error (exit 2).
    ``purpose``: what the config is for (config/budget.py: run, free_run,
    daemon, ...), which selects the costs of a run that count."""
    try:
        cfg = layers.load(config_path, sets)
        if full:
            for w in validate.require_valid(cfg, config_path, sets, purpose):
                click.echo(f"warning: {w.text}", err=True)
    except cfgmod.ConfigError as e:
        raise click.UsageError(f"config error: {e}\n{hint_for(e)}") from None
    except validate.ConfigErrors as e:
        lines = "\n".join(f"config error: {x}" for x in e.errors)
        raise click.UsageError(f"{lines}\n{HINT}") from None
    return cfg


def target(config_path: Optional[str], socket_path: Optional[str]) -> Any:
    """Where a client command finds the daemon (furuta_rt.runtime.client.Target):
    --socket, else the runtime directory of --config, else the default one."""
    if socket_path:
        return Path(socket_path)
    if config_path:
        return load(config_path, full=False)
    return cfgmod.defaults()


def client_call(fn: Any, *args: Any, **kw: Any) -> Any:

    try:
        return fn(*args, **kw)
    except ClientError as e:
        raise click.ClickException(str(e)) from None


force_option = click.option("--force", is_flag=True, help="Overwrite output files that exist.")


def output_path(
    path: Optional[str], force: bool, option: str, suffix: Optional[str] = None
) -> Optional[Path]:
    """An output file checked before any work: its directory exists and is
    writable, it is not a directory, and it is not overwritten without
    --force.  ``suffix``: the name the writer really uses (numpy's savez
    appends .npz), which is the one returned (and printed)."""
    if path is None:
        return None
    try:  # a dangling link, another user's link on the way: furuta_rt/outfiles.py
        return outfiles.check_file(path, force, option, suffix)
    except outfiles.OutputError as e:
        raise click.UsageError(str(e)) from None


def output_dir(path: str, force: bool, option: str) -> Path:
    """An output directory made (this user's) or checked before any work: one
    that exists must be this user's, not writable by others, and empty unless
    --force (furuta_rt/outfiles.py)."""
    try:
        return outfiles.check_dir(path, force, option)
    except outfiles.OutputError as e:
        raise click.UsageError(str(e)) from None


@contextlib.contextmanager
def runtime_errors(what: str) -> Iterator[None]:
    """What can go wrong once a run starts, as a message and exit 1, never a
    traceback: a backend that does not open (a missing /dev/comedi0), a log or
    runtime directory that cannot be written, the RT privileges missing."""
    try:
        yield
    except (CoreError, LogError, ServerError) as e:
        raise click.ClickException(f"{what}: {e}") from None
    except OSError as e:
        name = f" {e.filename}:" if getattr(e, "filename", None) else ""
        raise click.ClickException(f"{what}:{name} {e.strerror or e}") from None


def json_safe(o: Any) -> Any:
    """NaN (a run that tripped before its window) as null: strict JSON."""
    if isinstance(o, float) and o != o:
        return None
    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    return o


def log_dir_of(config_path: Optional[str]) -> Path:
    """The log directory of a config (the default one without)."""
    cfg = load(config_path, full=False) if config_path else cfgmod.defaults()
    return dirs.log_dir(cfg)


def _fmt(v: float, width: int = 10) -> str:
    return f"{v:{width}.4f}" if v == v else f"{'nan':>{width}}"


def format_indexes(s: Dict[str, Any], tripped: bool = False) -> str:
    t1, t2 = s["window"]
    rows = [
        ("MAV{e}", "rad", s["mav_e"]),
        ("RMS{e}", "rad", s["rms_e"]),
        ("RMS{tau}", "N·m", s["rms_tau"]),
        ("IAE(t2)", "rad·s", s["iae"]),
        ("ISE(t2)", "rad²·s", s["ise"]),
    ]
    lines = [
        f"indexes over [{t1:g}, {t2:g}] s ({s.get('positions', 'true')} positions, "
        "applied torque)" + (" -- TRIPPED: of a run cut short, not comparable" if tripped else "")
    ]
    mark = "  (tripped)" if tripped else ""
    lines += [f"  {name:<10} {_fmt(v)}  [{unit}]{mark}" for name, unit, v in rows]
    lines.append(
        f"  {'IAE fit':<10} m = {_fmt(s['iae_fit']['m'], 0)}  b = {_fmt(s['iae_fit']['b'], 0)}"
    )
    lines.append(
        f"  {'ISE fit':<10} m = {_fmt(s['ise_fit']['m'], 0)}  b = {_fmt(s['ise_fit']['b'], 0)}"
    )
    return "\n".join(lines)
