"""``furuta-rt run`` and ``furuta-rt daemon``: an experiment, or the service."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional

import click

from furuta_rt import controllers
from furuta_rt.cli.common import (
    config_option,
    json_safe,
    load,
    set_option,
)
from furuta_rt.hw import backends
from furuta_rt.runtime import daemon as dmod
from furuta_rt.runtime import logs
from furuta_rt.runtime import run as rtrun
from furuta_rt.runtime.errors import OutputUnknown
from furuta_rt.runtime.realtime import StatusLine
from furuta_rt.study import experiment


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


@click.command()
@config_option
@set_option
@click.option("--free-run", is_flag=True,
              help="Run the simulation as fast as possible instead of in real time.")
@click.option("--summary-json", type=click.Path(dir_okay=False), default=None,
              help="Write the indexes (and loop statistics) as JSON here.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Also write every tick's record here (.npz).")
@click.option("--quiet", is_flag=True, help="No live status line.")
def run(config_path: str, sets: List[str], free_run: bool, summary_json: Optional[str],
        log_path: Optional[str], quiet: bool) -> None:
    """Run the configured experiment and print the paper's indexes.

    In real time (the default) the supervisor arms by itself once the catch
    window holds, runs experiment.duration_s, stops with zero torque and
    writes a run log; --free-run runs the simulated rig flat out in one call."""
    cfg = load(config_path, sets)
    mode = "free_run" if free_run or cfg["loop"]["pacing"] == "free_run" else "realtime"

    if mode == "free_run" and not backends.virtual_time_ok(cfg):
        raise click.UsageError("--free-run needs a simulated clock: backend.kind: sim, or the "
                               "simulated board with backend.simulated.time_base: ticks (hardware "
                               "runs in real time)")
    ctrl = cfg["controller"]["kind"]
    ref = cfg["reference"]
    rig = "simulated rig" if cfg["backend"]["kind"] == "sim" else f"backend {cfg['backend']['kind']}"
    click.echo(
        f"furuta-rt: {controllers.get(ctrl).label}, q_d1 = {ref['amplitude_rad']:g}·sin("
        f"{ref['omega_rad_s']:g} t) rad, {cfg['experiment']['duration_s']:g} s, "
        f"T = {cfg['loop']['period_s'] * 1e3:g} ms, {rig}, {mode}"
    )
    if mode == "free_run":
        result = experiment.free_run(cfg)
    else:
        status = None if quiet or not sys.stderr.isatty() else StatusLine(sys.stderr)
        try:
            result = rtrun.realtime(cfg, status_line=status,
                                    warn=lambda m: click.echo(f"warning: {m}", err=True))
        except (PermissionError, dmod.DaemonError) as e:
            raise click.ClickException(str(e)) from None
        except OutputUnknown as e:
            _output_unknown(e)
    s = experiment.summary(result)
    click.echo(format_indexes(s))
    dur = cfg["experiment"]["duration_s"]
    if mode == "free_run":
        click.echo(f"  C loop wall time {s['sim_wall_s'] * 1e3:.1f} ms "
                   f"({dur / s['sim_wall_s']:.0f}× real time), {s['ticks']} ticks")
    if result.loop:
        lp = result.loop
        lat = lp["wake_latency_us"]
        click.echo(f"  loop {lp['policy']} prio {lp['priority']}: {lp['ticks']} ticks, "
                   f"{lp['overruns']} overruns, {lp['ring_drops']} ring drops, wake latency "
                   f"p50 {lat['p50']:.1f} / p99 {lat['p99']:.1f} / max {lat['max']:.1f} us")
    if result.log_path:
        click.echo(f"  run log {result.log_path}")
    if result.state == "TRIPPED":
        click.echo(f"  TRIPPED: {result.trip_cause} (torque was set to zero)", err=True)
    if summary_json:
        Path(summary_json).write_text(json.dumps(json_safe(s), indent=2) + "\n")
    if log_path:

        logs.write_npz(log_path, result.records, cfg)
    if result.state == "TRIPPED":
        sys.exit(3)


@click.command()
@config_option
@set_option
def daemon(config_path: str, sets: List[str]) -> None:
    """Run as a service: start the loop at zero torque, wait for `arm`.

    Stops on SIGTERM or SIGINT (zero torque, log flushed, exit 0); a second
    SIGINT exits at once, still writing zero torque."""
    cfg = load(config_path, sets)
    try:
        dmod.serve(cfg, mode="daemon", warn=lambda m: click.echo(f"warning: {m}", err=True))
    except (PermissionError, dmod.DaemonError) as e:
        raise click.ClickException(str(e)) from None
    except OutputUnknown as e:
        _output_unknown(e)


#: the exit status when zero torque could not be written at the stop
EXIT_OUTPUT_UNKNOWN = 4


def _output_unknown(e: OutputUnknown) -> None:
    try:
        click.echo(f"error: {e}", err=True)
    except OSError:
        pass
    sys.exit(EXIT_OUTPUT_UNKNOWN)
