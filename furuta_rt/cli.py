"""The ``furuta-rt`` command line: click commands only (parse, call, print).

Config errors are click usage errors (exit 2) that name the key path, the
value and what is allowed, raised before anything moves.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import click

from . import config as cfgmod

CONTROLLER_NAMES = {"fl": "tau_fl (eq. 11)", "pid": "tau_pid (eq. 53)", "ot": "tau_ot (eq. 56)",
                    "none": "no control (zero torque)"}
HINT = ("Hint: fix the file or override it with --set KEY.PATH=VALUE; "
        "`furuta-rt check --config FILE` lists every problem.")

config_option = click.option("--config", "config_path", required=True,
                             type=click.Path(dir_okay=False),
                             help="YAML config, e.g. configs/paper/fl-fast.yaml.")
set_option = click.option("--set", "sets", multiple=True, metavar="KEY.PATH=VALUE",
                          help="Override a config value (repeatable); beats the file.")


def _load(config_path: str, sets: Sequence[str] = (), full: bool = True) -> Dict[str, Any]:
    """Load and validate a config; a bad one is a usage error (exit 2)."""
    from . import validate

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


def _client_call(fn: Any, *args: Any, **kw: Any) -> Any:
    from .client import ClientError

    try:
        return fn(*args, **kw)
    except ClientError as e:
        raise click.ClickException(str(e)) from None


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


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="furuta-rt")
def main() -> None:
    """furuta-rt: real-time arm trajectory tracking for a Furuta pendulum."""


# ---- run and daemon ------------------------------------------------------------


@main.command()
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
    from . import experiment

    cfg = _load(config_path, sets)
    mode = "freerun" if free_run or cfg["loop"]["clock"] == "freerun" else "realtime"
    from . import backends

    if mode == "freerun" and not backends.virtual_time_ok(cfg):
        raise click.UsageError("--free-run needs a simulated clock: backend.kind: sim, or the "
                               "simulated board with backend.simulated.clock: ticks (hardware "
                               "runs in real time)")
    ctrl = cfg["controller"]["kind"]
    ref = cfg["reference"]
    rig = "simulated rig" if cfg["backend"]["kind"] == "sim" else f"backend {cfg['backend']['kind']}"
    click.echo(
        f"furuta-rt: {CONTROLLER_NAMES[ctrl]}, q_d1 = {ref['amplitude_rad']:g}·sin("
        f"{ref['omega_rad_s']:g} t) rad, {cfg['experiment']['duration_s']:g} s, "
        f"T = {cfg['loop']['period_s'] * 1e3:g} ms, {rig}, {mode}"
    )
    run_log = None
    if mode == "freerun":
        result = experiment.free_run(cfg)
    else:
        result, run_log = _run_realtime(cfg, quiet)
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
    if run_log:
        click.echo(f"  run log {run_log}")
    if result.state == "TRIPPED":
        click.echo(f"  TRIPPED: {result.trip_cause} (torque was set to zero)", err=True)
    if summary_json:
        Path(summary_json).write_text(json.dumps(_json_safe(s), indent=2) + "\n")
    if log_path:
        from . import logs

        logs.write_npz(log_path, result.records, cfg)
    if result.state == "TRIPPED":
        sys.exit(3)


def _json_safe(o: Any) -> Any:
    """NaN (a run that tripped before its window) as null: strict JSON."""
    if isinstance(o, float) and o != o:
        return None
    if isinstance(o, dict):
        return {k: _json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_json_safe(v) for v in o]
    return o


def _run_realtime(cfg: Dict[str, Any], quiet: bool):
    from . import daemon, experiment, supervisor
    from .realtime import StatusLine, loop_summary

    import time

    status = None if quiet or not sys.stderr.isatty() else StatusLine(sys.stderr)
    t0 = time.monotonic()
    try:
        sup = daemon.serve(cfg, mode="run", status_line=status, keep_records=True,
                           warn=lambda m: click.echo(f"warning: {m}", err=True))
    except (PermissionError, daemon.DaemonError) as e:
        raise click.ClickException(str(e)) from None
    recs = sup.records()
    run = supervisor.run_window(cfg, recs)
    t1, t2 = cfg["experiment"]["window_s"]
    assert sup.loop is not None and sup.ring is not None
    result = experiment.RunResult(recs, experiment.safe_indexes(run, t1, t2), float("nan"),
                                  loop=loop_summary(sup.loop, sup.ring, recs),
                                  trip_cause=sup.trip_cause,
                                  state="TRIPPED" if any(e["event"] == "trip" for e in sup.events)
                                  else "ARMED")
    result.sim_wall_s = time.monotonic() - t0  # the whole real-time run
    return result, sup.log_path


@main.command()
@config_option
@set_option
def daemon(config_path: str, sets: List[str]) -> None:
    """Run as a service: start the loop at zero torque, wait for `arm`.

    Stops on SIGTERM or SIGINT (zero torque, log flushed, exit 0); a second
    SIGINT exits at once, still writing zero torque."""
    from . import daemon as dmod

    cfg = _load(config_path, sets)
    try:
        dmod.serve(cfg, mode="daemon", warn=lambda m: click.echo(f"warning: {m}", err=True))
    except (PermissionError, dmod.DaemonError) as e:
        raise click.ClickException(str(e)) from None


# ---- the control socket ----------------------------------------------------------


@main.command()
@config_option
@click.option("--json", "as_json", is_flag=True, help="Print the status as JSON.")
def status(config_path: str, as_json: bool) -> None:
    """Show the state of the daemon that uses this config."""
    from . import client

    cfg = _load(config_path, full=False)
    st = _client_call(client.status, cfg)
    if as_json:
        click.echo(json.dumps(st, indent=2))
        return
    click.echo(f"state {st['state']} (loop {st['loop_state']}), controller {st['controller']}"
               + (f", tripped: {st['trip_cause']}" if st["state"] == "TRIPPED" else ""))
    if "t" in st:
        click.echo(f"t {st['t']:.3f} s  q1 {st['q1_m']:+.4f}  q2 {st['q2_m']:+.4f} rad  "
                   f"tau {st['tau']:+.4f} N·m")
    click.echo(f"ticks {st['ticks']}, overruns {st['overruns']}, ring drops {st['ring_drops']}, "
               f"worst wake latency {st['wake_latency_us_max']:.0f} us")
    click.echo(f"log {st['log']}")


def _simple(cmd: str, doc: str) -> None:
    @main.command(name=cmd, help=doc)
    @config_option
    def _cmd(config_path: str) -> None:
        from . import client

        cfg = _load(config_path, full=False)
        reply = _client_call(client.request, cfg, cmd)
        click.echo(f"{cmd}: {reply.get('state', 'ok')}")


_simple("arm", "Arm the daemon: control engages once the catch window holds.")
_simple("disarm", "Disarm the daemon: zero torque, the loop keeps running.")
_simple("stop", "Stop the daemon: zero torque, log flushed, the process exits.")


@main.command(name="set")
@config_option
@click.argument("assignments", nargs=-1, required=True, metavar="KEY.PATH=VALUE...")
def set_cmd(config_path: str, assignments: List[str]) -> None:
    """Change gains, the reference or limits of a running daemon, as one set."""
    from . import client

    cfg = _load(config_path, full=False)
    reply = _client_call(client.request, cfg, "set", set=list(assignments))
    for k, v in reply["changed"].items():
        click.echo(f"set {k} = {v!r}")


@main.group()
def sim() -> None:
    """Act on the simulated rig of a running daemon (backend.kind: sim)."""


@sim.command(name="push")
@config_option
@click.option("--tau-arm", type=float, default=0.0, show_default=True, help="Torque on the arm, N·m.")
@click.option("--tau-pend", type=float, default=0.0, show_default=True,
              help="Torque on the pendulum joint, N·m.")
@click.option("--seconds", type=float, default=0.1, show_default=True, help="How long, s.")
def sim_push(config_path: str, tau_arm: float, tau_pend: float, seconds: float) -> None:
    """Push the simulated pendulum: an external torque for a while."""
    from . import client

    cfg = _load(config_path, full=False)
    _client_call(client.request, cfg, "sim", disturb=[tau_arm, tau_pend], for_s=seconds)
    click.echo(f"pushed: arm {tau_arm:g} N·m, pendulum {tau_pend:g} N·m for {seconds:g} s")


@sim.command(name="place")
@config_option
@click.argument("state", nargs=4, type=float, metavar="Q1 Q2 DQ1 DQ2")
def sim_place(config_path: str, state: Sequence[float]) -> None:
    """Put the simulated rig in a state (rad, rad/s), e.g. upright: 0 0 0 0."""
    from . import client

    cfg = _load(config_path, full=False)
    _client_call(client.request, cfg, "sim", state=list(state))
    click.echo("placed: q1 {:g} q2 {:g} rad, dq1 {:g} dq2 {:g} rad/s".format(*state))


@sim.command(name="stall")
@config_option
@click.option("--seconds", type=float, default=1.0, show_default=True,
              help="How long the next backend read blocks, s (at most 60).")
def sim_stall(config_path: str, seconds: float) -> None:
    """Stall the real-time thread as a stuck driver would (fault injection:
    WATCHDOG=1 stops, and under systemd WatchdogSec then kills the service)."""
    from . import client

    cfg = _load(config_path, full=False)
    _client_call(client.request, cfg, "sim", stall_s=seconds)
    click.echo(f"stalled: the next tick blocks for {seconds:g} s")


# ---- checks and safety -------------------------------------------------------------


@main.command()
@config_option
@set_option
@click.option("--json", "as_json", is_flag=True, help="Print the findings and tuning checks as JSON.")
def check(config_path: str, sets: List[str], as_json: bool) -> None:
    """Validate a config (every problem, not just the first) and check the tuning."""
    from . import validate

    try:
        text = Path(config_path).read_text()
    except OSError as e:
        raise click.UsageError(f"config error: --config: cannot read {config_path} ({e.strerror})")
    try:
        cfg, errors, found = validate.check_text(text, sets, config_path)
    except cfgmod.ConfigError as e:
        raise click.UsageError(f"config error: {e}\n{HINT}") from None
    errs = [str(e) for e in errors] + [str(f.as_error(config_path)) for f in found if f.level == "error"]
    warns = [str(f) for f in found if f.level == "warning"]
    tuning: Dict[str, Any] = {}
    if cfg is not None and not errors:
        tuning = _tuning(cfg)
    if as_json:
        click.echo(json.dumps({"ok": not errs, "errors": errs, "warnings": warns,
                               "tuning": tuning}, indent=2, default=str))
    else:
        for e in errs:
            click.echo(f"error: {e}")
        for w in warns:
            click.echo(w)
        for line in tuning.get("verdicts", []):
            click.echo(f"tuning: {line}")
        if not errs:
            click.echo(f"{config_path}: ok")
    if errs:
        sys.exit(2)


def _tuning(cfg: Dict[str, Any]) -> Dict[str, Any]:
    from . import analysis

    return analysis.tuning_checks(cfg)


@main.command(name="safe-off")
@config_option
@set_option
def safe_off(config_path: str, sets: List[str]) -> None:
    """Open the backend and write zero torque; nothing else (systemd's ExecStopPost)."""
    from . import backends

    cfg = _load(config_path, sets, full=False)
    try:
        be = backends.open_backend(cfg, calibrated=False)  # zero needs no calibration
        be.safe_off()
    except Exception as e:  # every failure here must be loud
        raise click.ClickException(f"safe-off failed: {e}") from None
    click.echo(f"safe-off: zero torque written ({cfg['backend']['kind']} backend)")


@main.group()
def hw() -> None:
    """The hardware: look at the board without moving anything."""


@hw.command(name="probe")
@config_option
@set_option
@click.option("--seconds", type=float, default=3.0, show_default=True,
              help="How long to read the encoders, s.")
def hw_probe(config_path: str, sets: List[str], seconds: float) -> None:
    """Open the board, list its subdevices, read both encoders (counts and
    degrees) for a few seconds, write zero torque.  Never applies torque."""
    cfg = _load(config_path, sets, full=False)
    if cfg["backend"]["kind"] != "s626":
        raise click.UsageError("hw probe needs backend.kind: s626")
    from . import s626
    from .core import CoreError

    uncalibrated = {f"backend.s626.{k}" for k in s626.missing_rig_values(cfg)}
    for f in s626.findings(cfg):  # the probe is how a rig gets calibrated
        if f.level == "error" and f.path not in uncalibrated:
            raise click.UsageError(f"config error: {f.as_error(config_path)}\n{HINT}")
    try:
        s626.probe(cfg, seconds, click.echo)
    except (CoreError, OSError, ValueError) as e:
        raise click.ClickException(str(e)) from None


# ---- logs -------------------------------------------------------------------------------


@main.group()
def log() -> None:
    """Run logs: list them, dump one, or watch a running daemon."""


def _log_dir(config_path: Optional[str]) -> Path:
    from . import dirs

    cfg = _load(config_path, full=False) if config_path else cfgmod.defaults()
    return dirs.log_dir(cfg)


@log.command(name="ls")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="The config whose log directory to list (default: the default one).")
def log_ls(config_path: Optional[str]) -> None:
    """List the runs in the log directory."""
    from . import logs

    d = _log_dir(config_path)
    runs = logs.list_runs(d)
    if not runs:
        click.echo(f"no runs in {d}")
        return
    for p in runs:
        name, desc = logs.summary_line(p)
        click.echo(f"{name}  {desc}")


@log.command(name="dump")
@click.argument("run_name", required=False, metavar="RUN")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), default=None,
              help="The config whose log directory (or daemon, with --live) to use.")
@click.option("--format", "fmt", type=click.Choice(["csv", "npz", "json"]), default="csv",
              show_default=True)
@click.option("--from", "t_from", type=float, default=None,
              help="From this trajectory time, s (t = 0 before control engages).")
@click.option("--to", "t_to", type=float, default=None, help="Up to this trajectory time, s.")
@click.option("--engagement", type=int, default=None,
              help="Only the N-th engagement (1 = first, -1 = last): t restarts at 0 at each.")
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default=None,
              help="Write here instead of standard output (npz needs it).")
@click.option("--live", is_flag=True, help="Read the ring of the running daemon instead.")
@click.option("--seconds", type=float, default=5.0, show_default=True,
              help="With --live: how long to watch, s.")
def log_dump(run_name: Optional[str], config_path: Optional[str], fmt: str, t_from: Optional[float],
             t_to: Optional[float], engagement: Optional[int], out_path: Optional[str], live: bool,
             seconds: float) -> None:
    """Dump a run (a name from `log ls`, a unique part of it, `latest`, or a path)."""
    import io

    import numpy as np

    from . import logs

    if fmt == "npz" and not out_path:
        raise click.UsageError("--format npz needs --out PATH")
    meta: Dict[str, Any] = {}
    if live:
        if not config_path:
            raise click.UsageError("--live needs --config FILE to find the daemon")
        from . import client

        cfg = _load(config_path, full=False)
        chunks, lost = [], 0
        for recs, l in _client_call(lambda: list(client.live_records(cfg, seconds))):
            chunks.append(recs)
            lost += l
        recs = np.concatenate(chunks) if chunks else np.zeros(0, dtype=logs.RECORD_DTYPE)
        if lost:
            click.echo(f"warning: {lost} records were overwritten before they could be read",
                       err=True)
        meta = {"source": "live", "lost": lost}
    else:
        if not run_name:
            raise click.UsageError("give a RUN (see `furuta-rt log ls`) or --live")
        try:
            path = logs.find_run(_log_dir(config_path), run_name)
            run_log = logs.read_run(path)
        except logs.LogError as e:
            raise click.ClickException(str(e)) from None
        if run_log.truncated_at is not None:
            click.echo(f"warning: {path} ends in an incomplete block at byte offset "
                       f"{run_log.truncated_at} (the writer was killed?); the "
                       f"{len(run_log.records)} complete records before it are dumped", err=True)
        recs = run_log.records
        meta = {"source": str(path), "header": run_log.header, "events": run_log.events}
    n_rec = len(logs.engagements(recs))
    if engagement is not None:
        n_ev = sum(1 for e in meta.get("events", []) if e.get("event") == "engage")
        if meta.get("events") is not None and n_ev != n_rec:
            click.echo(f"warning: the run's events show {n_ev} engagements but its records "
                       f"{n_rec} (the ring dropped records); --engagement counts the records",
                       err=True)
        try:
            recs = logs.select_engagement(recs, engagement)
        except logs.LogError as e:
            raise click.UsageError(f"--engagement {engagement}: {e}") from None
    elif (t_from is not None or t_to is not None) and n_rec > 1:
        click.echo(f"warning: this run engaged {n_rec} times and t "
                   "restarts at each; --engagement N selects one", err=True)
    recs = logs.select(recs, t_from, t_to)
    if fmt == "npz":
        logs.write_npz(out_path, recs, meta.get("header", {}).get("config", {}), {"dump": {
            k: v for k, v in meta.items() if k != "header"}})
        click.echo(f"{len(recs)} records -> {out_path}", err=True)
        return
    buf = io.StringIO()
    if fmt == "csv":
        logs.to_csv(recs, buf)
    else:
        logs.to_json(recs, {k: v for k, v in meta.items()}, buf)
    if out_path:
        Path(out_path).write_text(buf.getvalue())
        click.echo(f"{len(recs)} records -> {out_path}", err=True)
    else:
        click.echo(buf.getvalue(), nl=False)


def _register_optional() -> None:
    """Commands that live in their own modules."""
    try:
        from .cli_analysis import design, report
    except ImportError:  # pragma: no cover
        return
    main.add_command(design)
    main.add_command(report)
    from .cli_sweep import sweep, tune

    main.add_command(sweep)
    main.add_command(tune)


_register_optional()

if __name__ == "__main__":  # pragma: no cover
    main()
