"""The ``furuta-rt`` command line: click commands only (parse, call, print)."""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import click

from . import config as cfgmod

CONTROLLER_NAMES = {"fl": "tau_fl (eq. 11)", "pid": "tau_pid (eq. 53)", "ot": "tau_ot (eq. 56)",
                    "none": "no control (zero torque)"}


def _load(config_path: str, sets: Sequence[str]) -> Dict[str, Any]:
    """Load a config; a bad one is a usage error (exit 2) that names the key."""
    try:
        return cfgmod.load_config(config_path, sets)
    except cfgmod.ConfigError as e:
        raise click.UsageError(
            f"config error: {e}\nHint: fix the file or override it with "
            "--set KEY.PATH=VALUE; `furuta-rt check --config FILE` lists every problem."
        ) from None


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
    lines = [f"indexes over [{t1:g}, {t2:g}] s (true positions, applied torque)"]
    lines += [f"  {name:<10} {_fmt(v)}  [{unit}]" for name, unit, v in rows]
    lines.append(f"  {'IAE fit':<10} m = {_fmt(s['iae_fit']['m'], 0)}  b = {_fmt(s['iae_fit']['b'], 0)}")
    lines.append(f"  {'ISE fit':<10} m = {_fmt(s['ise_fit']['m'], 0)}  b = {_fmt(s['ise_fit']['b'], 0)}")
    return "\n".join(lines)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="furuta-rt")
def main() -> None:
    """furuta-rt: real-time arm trajectory tracking for a Furuta pendulum."""


@main.command()
@click.option("--config", "config_path", required=True, type=click.Path(dir_okay=False),
              help="YAML config, e.g. configs/paper/fl-fast.yaml.")
@click.option("--set", "sets", multiple=True, metavar="KEY.PATH=VALUE",
              help="Override a config value (repeatable); beats the file.")
@click.option("--free-run", is_flag=True,
              help="Run the simulation as fast as possible instead of in real time.")
@click.option("--summary-json", type=click.Path(dir_okay=False), default=None,
              help="Write the indexes (and loop statistics) as JSON here.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Write every tick's record here (.npz).")
@click.option("--quiet", is_flag=True, help="No live status line.")
def run(config_path: str, sets: List[str], free_run: bool, summary_json: Optional[str],
        log_path: Optional[str], quiet: bool) -> None:
    """Run the configured experiment on the simulated rig and print the indexes."""
    from . import experiment

    cfg = _load(config_path, sets)
    mode = "freerun" if free_run or cfg["loop"]["clock"] == "freerun" else "realtime"
    ctrl = cfg["controller"]["kind"]
    ref = cfg["reference"]
    click.echo(
        f"furuta-rt: {CONTROLLER_NAMES[ctrl]}, q_d1 = {ref['amplitude_rad']:g}·sin("
        f"{ref['omega_rad_s']:g} t) rad, {cfg['experiment']['duration_s']:g} s, "
        f"T = {cfg['loop']['period_s'] * 1e3:g} ms, simulated rig, {mode}"
    )
    try:
        if mode == "freerun":
            result = experiment.free_run(cfg)
        else:
            from . import realtime

            status = None if quiet or not sys.stderr.isatty() else realtime.StatusLine(sys.stderr)
            result = realtime.run_realtime(cfg, status=status, warn=lambda m: click.echo(
                f"warning: {m}", err=True))
    except PermissionError as e:
        raise click.ClickException(str(e)) from None
    s = experiment.summary(result)
    click.echo(format_indexes(s))
    dur = cfg["experiment"]["duration_s"]
    if mode == "freerun":
        click.echo(f"  C loop wall time {s['sim_wall_s'] * 1e3:.1f} ms "
                   f"({dur / s['sim_wall_s']:.0f}× real time), {s['ticks']} ticks")
    if result.loop:
        lp = result.loop
        lat = lp["wake_latency_us"]
        click.echo(f"  loop {lp['policy']} prio {lp['priority']}: {lp['ticks']} ticks, "
                   f"{lp['overruns']} overruns, {lp['ring_drops']} ring drops, wake latency "
                   f"p50 {lat['p50']:.1f} / p99 {lat['p99']:.1f} / max {lat['max']:.1f} us")
    if result.state == "TRIPPED":
        click.echo(f"  TRIPPED: {result.trip_cause} (torque was set to zero)", err=True)
    if summary_json:
        Path(summary_json).write_text(json.dumps(s, indent=2) + "\n")
    if log_path:
        from . import logs

        logs.write_npz(log_path, result.records, cfg)
    if result.state == "TRIPPED":
        sys.exit(3)


if __name__ == "__main__":  # pragma: no cover
    main()
