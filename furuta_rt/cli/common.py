"""What every command shares: the --config and --set options, loading and
validating a config (a bad one is a usage error, exit 2, naming the key
path, the value and what is allowed, before anything moves), client errors
as messages, strict JSON."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Optional, Sequence

import click

from furuta_rt import config as cfgmod
from furuta_rt.config import checks as validate
from furuta_rt.runtime import dirs
from furuta_rt.runtime.client import ClientError

HINT = ("Hint: fix the file or override it with --set KEY.PATH=VALUE; "
        "`furuta-rt check --config FILE` lists every problem.")

config_option = click.option("--config", "config_path", required=True,
                             type=click.Path(dir_okay=False),
                             help="YAML config, e.g. configs/paper/fl-fast.yaml.")
set_option = click.option("--set", "sets", multiple=True, metavar="KEY.PATH=VALUE",
                          help="Override a config value (repeatable); beats the file.")


def load(config_path: str, sets: Sequence[str] = (), full: bool = True) -> Dict[str, Any]:
    """Load and validate a config; a bad one is a usage error (exit 2)."""
    try:
        cfg = cfgmod.load_config(config_path, sets)
        if full:
            for w in validate.require_valid(cfg, config_path):
                click.echo(f"warning: {w}", err=True)
    except cfgmod.ConfigError as e:
        raise click.UsageError(f"config error: {e}\n{HINT}") from None
    except validate.ConfigErrors as e:
        lines = "\n".join(f"config error: {x}" for x in e.errors)
        raise click.UsageError(f"{lines}\n{HINT}") from None
    return cfg


def client_call(fn: Any, *args: Any, **kw: Any) -> Any:

    try:
        return fn(*args, **kw)
    except ClientError as e:
        raise click.ClickException(str(e)) from None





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


def format_indexes(s: Dict[str, Any]) -> str:
    t1, t2 = s["window"]
    rows = [
        ("MAV{e}", "rad", s["mav_e"]),
        ("RMS{e}", "rad", s["rms_e"]),
        ("RMS{tau}", "N·m", s["rms_tau"]),
        ("IAE(t2)", "rad·s", s["iae"]),
        ("ISE(t2)", "rad²·s", s["ise"]),
    ]
    lines = [f"indexes over [{t1:g}, {t2:g}] s ({s.get('positions', 'true')} positions, "
             "applied torque)"]
    lines += [f"  {name:<10} {_fmt(v)}  [{unit}]" for name, unit, v in rows]
    lines.append(f"  {'IAE fit':<10} m = {_fmt(s['iae_fit']['m'], 0)}  b = {_fmt(s['iae_fit']['b'], 0)}")
    lines.append(f"  {'ISE fit':<10} m = {_fmt(s['ise_fit']['m'], 0)}  b = {_fmt(s['ise_fit']['b'], 0)}")
    return "\n".join(lines)
