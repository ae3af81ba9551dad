"""Commissioning commands: ``furuta-rt identify`` and ``furuta-rt hw calibrate``
(registered in furuta_rt/cli/__init__.py).  docs/commissioning.md walks
through them."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Callable, Dict, List, NoReturn, Optional, Sequence, Tuple

import click

from furuta_rt import config as cfgmod
from furuta_rt import outfiles, safestop
from furuta_rt.cli.common import (
    HINT,
    config_option,
    force_option,
    json_safe,
    load,
    output_path,
    set_option,
)
from furuta_rt.config.types import Config
from furuta_rt.core import CoreError
from furuta_rt.engine import checks as validate
from furuta_rt.engine import logs
from furuta_rt.hw import backends
from furuta_rt.hw import calibrate as cal
from furuta_rt.runtime import dirs
from furuta_rt.runtime import run as rtrun
from furuta_rt.runtime.daemon import DaemonError
from furuta_rt.runtime.realtime import LineProgress
from furuta_rt.study import identify as idm


def _realtime(guard: safestop.Guard) -> Callable[[Config], Tuple[Any, str]]:
    """An excitation run in real time, the way `furuta-rt run` runs one, with
    its progress on stderr every 5 s (it lasts identify.duration_s); a stop
    signal the daemon's loop took for its safe stop ends the command."""

    def run(xcfg: Config) -> Tuple[Any, str]:
        progress = LineProgress(sys.stderr, "excitation run", float(xcfg.identify.duration_s))
        res = rtrun.realtime(
            xcfg, status_line=progress, warn=lambda m: click.echo(f"warning: {m}", err=True)
        )
        guard.check()
        return res.records, res.log_path or "real time"

    return run


def _write(path: Path, option: str, text: str) -> None:
    try:
        outfiles.write_text(path, text)
    except OSError as e:
        raise click.ClickException(f"{option} {path}: cannot write it ({e.strerror})") from None


def _stopped(what: str, e: safestop.StopSignal) -> NoReturn:
    click.echo(f"{what}: stopped by {e.name} (zero torque written); nothing written", err=True)
    sys.exit(e.exit_code)


def excitation_text(x: Config) -> str:
    """What an excitation run runs, as docs/commissioning.md says it: the
    identify.tones tones and, apart, the slow reversal sweep (the reference
    carries it as one more sine, so the reference has tones + 1 of them)."""
    ic = x.identify
    sweep = f" plus a {ic.reversal_hz:g} Hz reversal sweep" if ic.reversal_amplitude_rad > 0 else ""
    return (
        f"arm PD on a {ic.tones}-tone multisine ({ic.f_min_hz:g}..{ic.f_max_hz:g} Hz)"
        f"{sweep}, {ic.duration_s:g} s, pendulum hanging"
    )


def stall_lines(runs: Dict[str, Dict[str, Any]]) -> List[str]:
    """The loop's stalls in each run, said (they were only in the JSON)."""
    out = []
    for name, info in runs.items():
        if info.get("stalls"):
            out.append(
                f"{name} run: {info['stalls']} stalls of the loop, {info['missed_periods']} "
                "missed periods (the rows around them are left out of the fit); a "
                "quieter machine or the loop's priority avoids them (docs/operator.md)"
            )
    return out


def _excitation_configs(cfg: Config, config_path: str) -> List[Config]:
    """The two excitation runs' configs, validated; a bad one is exit 2."""
    out = []
    for variant in (0, 1):
        x = idm.excitation_config(cfg, variant)
        try:
            for w in validate.require_valid(x, config_path):
                if variant == 0:
                    click.echo(str(w), err=True)
        except validate.ConfigErrors as e:
            lines = "\n".join(f"config error: {x}" for x in e.errors)
            raise click.UsageError(f"{lines}\n{HINT}") from None
        except cfgmod.ConfigError as e:
            raise click.UsageError(f"config error: {e}\n{HINT}") from None
        out.append(x)
    return out


@click.command()
@config_option
@set_option
@click.option(
    "--from-log",
    "from_logs",
    multiple=True,
    metavar="RUN",
    help="Fit logged runs instead of running the excitation (a run log name from "
    "`log ls`, `latest`, a path, or the npz of `run --log`); the first fits, "
    "the second validates; one run alone is split in halves.",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the identified `model:` section here (YAML).",
)
@click.option(
    "--json",
    "json_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write theta, theta_std, cond, validation and checks as JSON here.",
)
@force_option
def identify(
    config_path: str,
    sets: List[str],
    from_logs: Sequence[str],
    out_path: Optional[str],
    json_path: Optional[str],
    force: bool,
) -> None:
    """Identify theta1..theta9 of the config's rig (pendulum hanging).

    Uses the config's rig (backend, plant, limits, encoders), not its
    controller or reference: two excitation runs of the arm PD on a
    multisine (the first to fit, the second to validate; free-run on a
    simulated rig, real time on hardware), or logged runs; then the
    filtered-regression least-squares fit.  Nothing is written unless the
    fit is well conditioned and physically consistent."""
    # both outputs checked before any run (on hardware: before the excitation)
    out_checked = output_path(out_path, force, "--out")
    json_checked = output_path(json_path, force, "--json")
    try:
        with safestop.torque_guard() as guard:
            _identify(guard, config_path, sets, from_logs, out_checked, json_checked)
    except safestop.StopSignal as e:
        _stopped("identify", e)


def _identify(
    guard: safestop.Guard,
    config_path: str,
    sets: List[str],
    from_logs: Sequence[str],
    out_path: Optional[Path],
    json_path: Optional[Path],
) -> None:
    cfg = load(config_path, sets, full=False)
    if len(from_logs) > 2:
        raise click.UsageError("--from-log: one run (split in halves) or two (fit, validation)")
    if from_logs:
        try:
            runs = [idm.load_logged_run(r, dirs.log_dir(cfg)) for r in from_logs]
        except logs.LogError as e:
            raise click.ClickException(str(e)) from None
        fit_run, val_run = (runs[0], runs[1]) if len(runs) == 2 else idm.split_run(runs[0])
    else:
        xcfgs = _excitation_configs(cfg, config_path)
        problems = idm.check_limits(cfg, xcfgs[0]) + idm.check_limits(cfg, xcfgs[1])
        if problems:
            lines = "\n".join(f"  {p}" for p in dict.fromkeys(problems))
            raise click.UsageError(
                "the excitation does not fit this config (its limits, or "
                "where the pendulum starts); no run was started, no model "
                f"written:\n{lines}\n"
                "Lower the identify.* values named, or review the limits."
            )
        hardware = backends.of(cfg).drives_hardware(cfg)
        runs = []
        for name, x in zip(("fit", "validation"), xcfgs):
            if hardware:  # q2 = pi is where the pendulum hangs when the backend opens
                click.prompt(
                    f"Let the pendulum hang at rest for the {name} run, arm free, then press Enter",
                    default="",
                    show_default=False,
                )
            click.echo(f"excitation run ({name}): {excitation_text(x)}", err=True)
            try:
                runs.append(idm.run_excitation(x, realtime=_realtime(guard)))
                guard.check()
            except (CoreError, DaemonError, PermissionError, OSError) as e:
                raise click.ClickException(
                    f"the {name} run could not start (zero torque): {e}"
                ) from None
        fit_run, val_run = runs
    try:
        res = idm.identify_runs(fit_run, val_run, cfg)
    except idm.IdentifyError as e:
        raise click.ClickException(f"identification refused, no model written: {e}") from None
    click.echo(idm.table(res))
    click.echo(
        f"condition number (column-scaled regressor) {res.cond:.1f}; fit CPU {res.fit_cpu_s:.2f} s"
    )
    click.echo(
        f"validation ({res.runs['validation']['source']}): normalised prediction error "
        f"torque {res.validation['npe_torque']:.4f}, pendulum row "
        f"{res.validation['npe_pendulum']:.4f}"
    )
    for line in stall_lines(res.runs):
        click.echo(f"warning: {line}", err=True)
    for c in res.checks.values():
        mark = "ok " if c["ok"] else ("FAIL" if c.get("required", True) else "note")
        click.echo(f"  [{mark}] {c['what']}" + (f" (note: {c['note']})" if c.get("note") else ""))
    if res.poorly_determined:
        click.echo(
            "poorly determined (standard error > "
            f"{cfg.identify.poor_rel_std:.0%} of the value): " + ", ".join(res.poorly_determined)
        )
    failures = idm.required_failures(res)
    guard.check()
    if json_path:
        doc = json_safe({**res.as_json(), "written": not failures})
        _write(json_path, "--json", json.dumps(doc, indent=2) + "\n")
    if failures:
        raise click.ClickException(
            "the identified model is not physically consistent, no model "
            "written: " + "; ".join(failures)
        )
    if out_path:
        _write(out_path, "--out", idm.model_yaml(res, source=config_path))
        click.echo(f"model -> {out_path}")


@click.command(name="calibrate")
@config_option
@set_option
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the measured rig values as a config snippet here (YAML).",
)
@click.option(
    "--pulse-fraction",
    type=float,
    default=None,
    help="The torque pulse as a fraction of the backend's torque limit "
    "(backend.s626.tau_max_nm; the link: the board's clamp) "
    "(default: calibrate.pulse_fraction of the config).",
)
@force_option
def calibrate(
    config_path: str,
    sets: List[str],
    out_path: Optional[str],
    pulse_fraction: Optional[float],
    force: bool,
) -> None:
    """Find the rig's encoder and motor signs and counts per revolution.

    A guided procedure: encoder signs and counts per
    revolution (you turn each joint, prompted), the torque sign (a short
    pulse with the arm free) and the pendulum's hanging zero.  Never leaves
    torque on; prints (and with --out writes) the values as a config snippet."""
    cfg = load(config_path, sets, full=False)
    out = output_path(out_path, force, "--out")  # before the first torque
    try:
        cal.port_of(cfg)
    except cal.CalibrationError as e:
        raise click.UsageError(f"hw calibrate: {e}") from None
    try:
        result = cal.run(
            cfg,
            prompt=lambda m: click.echo(m),
            wait=lambda step, m: click.prompt(m, default="", show_default=False),
            pulse_fraction=pulse_fraction,
        )
    except cal.CalibrationError as e:
        raise click.ClickException(f"calibration stopped (zero torque written): {e}") from None
    except safestop.StopSignal as e:
        _stopped("hw calibrate", e)
    except (CoreError, OSError) as e:
        raise click.ClickException(f"calibration could not start: {e}") from None
    snippet = cal.snippet_of(result, cfg)
    click.echo(snippet)
    if out is not None:
        _write(out, "--out", snippet)
        click.echo(f"rig values -> {out}")
