"""``furuta-rt run`` and ``furuta-rt daemon``: an experiment, or the service."""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import click
import numpy as np

from furuta_rt import controllers, outfiles
from furuta_rt.cli.common import (
    config_option,
    force_option,
    format_indexes,
    json_safe,
    load,
    output_path,
    runtime_errors,
    set_option,
)
from furuta_rt.config import layers
from furuta_rt.core import lib
from furuta_rt.engine import experiment, logs, swingup
from furuta_rt.hw import backends
from furuta_rt.runtime import daemon as dmod
from furuta_rt.runtime import run as rtrun
from furuta_rt.runtime.errors import OutputUnknown
from furuta_rt.runtime.realtime import StatusLine, catch_text


def setup_logging() -> None:
    """The daemon's log to stderr: plain under journald (which adds the time
    and the level's priority), timestamped on a terminal."""
    h = logging.StreamHandler(sys.stderr)
    journal = bool(os.environ.get("JOURNAL_STREAM")) or not sys.stderr.isatty()
    h.setFormatter(
        logging.Formatter(
            "%(levelname)s: %(message)s" if journal else "%(asctime)s %(levelname)s: %(message)s"
        )
    )
    dmod.log.addHandler(h)
    dmod.log.setLevel(logging.INFO)
    dmod.log.propagate = False


def moved_window(window: Sequence[float], old_s: float, new_s: float) -> List[float]:
    """The window [t1, t2] kept at the same distance from the end of the run
    when its length changes from ``old_s`` to ``new_s`` (the paper's windows
    are the end of the run); its start cut at 0."""
    shift = new_s - old_s
    t1, t2 = float(window[0]) + shift, float(window[1]) + shift
    if t2 <= 0:
        raise click.UsageError(
            f"--duration {new_s:g}: the window {list(window)} ends "
            f"{old_s - float(window[1]):g} s before the end of the run, "
            "before this run starts; set experiment.window_s too"
        )
    return [max(0.0, t1), t2]


def config_identity(config_path: str, sets: Sequence[str]) -> Dict[str, Any]:
    """The config a run used: its path, the SHA-256 of the file and the --set;
    for a config layered from several files also ``layers``, each file's path
    and SHA-256 in order (``path`` and ``sha256`` then are the last file's)."""

    def one(p: str) -> Dict[str, Any]:
        try:
            digest: Optional[str] = hashlib.sha256(Path(p).read_bytes()).hexdigest()
        except OSError:
            digest = None
        return {"path": str(Path(p).resolve()), "sha256": digest}

    files = [one(p) for p in layers.paths_of(config_path)]
    out: Dict[str, Any] = {**files[-1], "sets": list(sets)}
    if len(files) > 1:
        out["layers"] = files
    return out


@click.command()
@config_option
@set_option
@click.option(
    "--free-run",
    is_flag=True,
    help="Run the simulation as fast as possible instead of in real time.",
)
@click.option(
    "--duration",
    "duration_s",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Run length, s: sets experiment.duration_s and moves "
    "experiment.window_s with it (same distance from the end).",
)
@click.option(
    "--summary-json",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the indexes (and loop statistics) as JSON here.",
)
@click.option(
    "--log",
    "log_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write every tick's record here (.npz is appended if missing).",
)
@force_option
@click.option("--quiet", is_flag=True, help="No live status line.")
def run(
    config_path: str,
    sets: List[str],
    free_run: bool,
    duration_s: Optional[float],
    summary_json: Optional[str],
    log_path: Optional[str],
    force: bool,
    quiet: bool,
) -> None:
    """Run the configured experiment and print the paper's indexes.

    In real time (the default) the supervisor arms by itself once the catch
    window holds, runs experiment.duration_s, stops with zero torque and
    writes a run log; --free-run runs the simulated rig flat out in one call."""
    sets = list(sets)
    if duration_s is not None and not math.isfinite(duration_s):
        raise click.BadParameter(f"{duration_s} is not a finite duration", param_hint="--duration")
    if duration_s is not None:
        base = load(config_path, sets, full=False)
        window = moved_window(base.experiment.window_s, base.experiment.duration_s, duration_s)
        sets += [
            f"experiment.duration_s={duration_s!r}",
            f"experiment.window_s=[{window[0]!r}, {window[1]!r}]",
        ]
    cfg = load(config_path, sets, purpose="free_run" if free_run else "run")
    summary_out = output_path(summary_json, force, "--summary-json")
    log_out = output_path(log_path, force, "--log", suffix=".npz")
    mode = "free_run" if free_run or cfg.loop.pacing == "free_run" else "realtime"

    if mode == "free_run" and not backends.virtual_time_ok(cfg):
        raise click.UsageError(
            "--free-run needs a simulated clock: backend.kind: sim, or the "
            "simulated board with backend.simulated.time_base: ticks (hardware "
            "runs in real time)"
        )
    ctrl = cfg.controller.kind
    ref = cfg.reference
    rig = backends.of(cfg).label(cfg)
    qd1 = (
        f"{ref.amplitude_rad:g}·sin({ref.omega_rad_s:g} t) rad"
        if ref.shape != "multisine"
        else f"a {len(ref.multisine.amplitudes_rad)}-tone multisine"
    )
    click.echo(
        f"furuta-rt: {controllers.get(ctrl).label}, q_d1 = {qd1}, "
        f"{cfg.experiment.duration_s:g} s, "
        f"T = {cfg.loop.period_s * 1e3:g} ms, {rig}, {mode}"
    )
    try:
        with runtime_errors("the run could not start"):
            if mode == "free_run":
                result = experiment.free_run(cfg)
            else:
                status = (
                    None
                    if quiet or not sys.stderr.isatty()
                    else StatusLine(sys.stderr, waiting_for=catch_text(cfg))
                )
                if catch_text(cfg) and not quiet:
                    click.echo(f"armed: waiting for {catch_text(cfg)}", err=True)
                result = rtrun.realtime(
                    cfg, status_line=status, warn=lambda m: click.echo(f"warning: {m}", err=True)
                )
    except OutputUnknown as e:
        _output_unknown(e)
    s = experiment.summary(result)
    s["controller"] = ctrl
    s["config"] = config_identity(config_path, sets)
    s["run_log"] = result.log_path
    if cfg.arming.mode == "swing_up" or cfg.safety.on_q2_limit == "swing_up":
        s["swing_up"] = swingup.summary(cfg, result.records)
        click.echo(swingup.format_summary(s["swing_up"]))
    tripped = result.state == "TRIPPED"
    if mode == "realtime" and not tripped and never_engaged(result.records):
        click.echo(
            "never engaged: stopped while waiting for "
            + (catch_text(cfg) or "control to engage")
            + "; no indexes (nothing was tracked)",
            err=True,
        )
        sys.exit(EXIT_NEVER_ENGAGED)
    if tripped:
        click.echo(
            f"TRIPPED: {result.trip_cause} (torque was set to zero); the indexes below "
            "are of a run cut short",
            err=True,
        )
    click.echo(format_indexes(s, tripped=tripped))
    dur = cfg.experiment.duration_s
    if mode == "free_run":
        click.echo(
            f"  C loop wall time {s['sim_wall_s'] * 1e3:.1f} ms "
            f"({dur / s['sim_wall_s']:.0f}× real time), {s['ticks']} ticks"
        )
    if result.loop:
        lp = result.loop
        lat = lp["wake_latency_us"]
        click.echo(
            f"  loop {lp['policy']} prio {lp['priority']}: {lp['ticks']} ticks, "
            f"{lp['overruns']} overruns, {lp['ring_drops']} ring drops, wake latency "
            f"p50 {lat['p50']:.1f} / p99 {lat['p99']:.1f} / max {lat['max']:.1f} us"
        )
    if result.log_path:
        click.echo(f"  run log {result.log_path}")
    with runtime_errors("writing the outputs"):
        if summary_out:
            outfiles.write_text(summary_out, json.dumps(json_safe(s), indent=2) + "\n")
            click.echo(f"  summary {summary_out}")
        if log_out:
            with outfiles.atomic_path(log_out) as tmp:  # a link there replaced, not followed
                logs.write_npz(tmp, result.records, cfg)
            click.echo(f"  records {log_out}")
    if tripped:
        sys.exit(3)


@click.command()
@config_option
@set_option
def daemon(config_path: str, sets: List[str]) -> None:
    """Run as a service: start the loop at zero torque, wait for `arm`.

    Stops on SIGTERM or SIGINT (zero torque, log flushed, exit 0); a second
    SIGINT exits at once, still writing zero torque."""
    cfg = load(config_path, sets, purpose="daemon")
    setup_logging()
    try:
        with runtime_errors("the daemon could not start"):
            dmod.serve(cfg, mode="daemon", warn=dmod.log.warning)
    except OutputUnknown as e:
        _output_unknown(e)


#: the exit status when zero torque could not be written at the stop
EXIT_OUTPUT_UNKNOWN = 4
#: the exit status of a run stopped (Ctrl-C, SIGTERM) before control engaged
EXIT_NEVER_ENGAGED = 5


def never_engaged(recs: Any) -> bool:
    """No tick of the run engaged control (FR_RECF_ENGAGED)."""
    return not bool(np.any(np.asarray(recs["flags"]) & lib.FR_RECF_ENGAGED))


def _output_unknown(e: OutputUnknown) -> None:
    try:
        click.echo(f"error: {e}", err=True)
    except OSError:
        pass
    sys.exit(EXIT_OUTPUT_UNKNOWN)
