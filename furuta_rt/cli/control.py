"""The control commands: status, arm, disarm, stop, set, and sim (act on the
simulated rig of a running daemon)."""

from __future__ import annotations

import json
from typing import Any, Dict, List, Optional, Sequence

import click
import yaml

from furuta_rt import controllers
from furuta_rt.cli.common import (
    LAYERED,
    LAYERED_HELP,
    client_call,
    load,
    target,
)
from furuta_rt.hw import backends
from furuta_rt.runtime import client, simcmd
from furuta_rt.runtime.errors import SupervisorError


def daemon_option(f: Any) -> Any:
    """--config (optional) and --socket: where the daemon is.  Without either,
    the default runtime directory's socket ($RUNTIME_DIRECTORY, else
    $XDG_RUNTIME_DIR/furuta-rt, else /tmp/furuta-rt-UID)."""
    f = click.option(
        "--socket",
        "socket_path",
        type=click.Path(dir_okay=False),
        default=None,
        help="The daemon's control socket (default: control.sock in the runtime directory).",
    )(f)
    return click.option(
        "--config",
        "config_path",
        type=click.Path(dir_okay=False),
        help="A config whose daemon.runtime_dir finds the daemon (only needed when it sets one)."
        + LAYERED_HELP,
        **LAYERED,
    )(f)


def _runs(reply: Dict[str, Any]) -> str:
    ctrl = reply.get("controller")
    if not ctrl:
        return ""
    label = controllers.REGISTRY[ctrl].label if ctrl in controllers.REGISTRY else ctrl
    return f" (the daemon runs {label})"


def _compare(config_path: Optional[str], reply: Dict[str, Any]) -> None:
    """Say so when --config names another controller than the daemon runs."""
    if not config_path or "controller" not in reply:
        return
    mine = load(config_path, full=False).controller.kind
    if mine != reply["controller"]:
        click.echo(
            f"warning: {config_path} configures controller {mine}, but the daemon "
            f"runs {reply['controller']}",
            err=True,
        )


@click.command()
@daemon_option
@click.option("--json", "as_json", is_flag=True, help="Print the status as JSON.")
def status(config_path: Optional[str], socket_path: Optional[str], as_json: bool) -> None:
    """Show the state of the running daemon."""

    st = client_call(client.status, target(config_path, socket_path))
    if as_json:
        click.echo(json.dumps(st, indent=2))
        return
    click.echo(
        f"state {st['state']} (loop {st['loop_state']}), controller {st['controller']}"
        + (f", tripped: {st['trip_cause']}" if st["state"] == "TRIPPED" else "")
        + (
            f", mode {st['mode']} ({st['catches']} catches, {st['falls']} falls)"
            if st.get("mode") not in (None, "idle", "control") or st.get("catches")
            else ""
        )
    )
    if st.get("waiting_for") == "catch":  # what the tick says it does now
        c = st["catch"]
        click.echo(
            f"waiting for the catch: {c['in_window_ticks']} of {c['hold_ticks']} ticks "
            "in a row inside the window (lift the pendulum upright)"
        )
    if st.get("output_unknown"):
        click.echo(
            "OUTPUT UNKNOWN: zero torque could not be written (device gone or I/O "
            "failing); the amplifier may still drive the motor: cut its power or "
            "enable (docs/safety.md)"
        )
    if st.get("loop_stalled"):
        click.echo(
            f"STALLED: the real-time loop has not ticked for {st['stalled_s']:.2f} s "
            f"(tick {st['ticks']}); the torque last written is held"
        )
    if st.get("log_incomplete"):
        click.echo(
            f"LOG INCOMPLETE: {st['log_dropped_blocks']} blocks lost "
            f"({st.get('log_refused_blocks', 0)} refused by the disk): "
            f"{st.get('log_error') or 'the disk is too slow'}"
        )
    if "t" in st:
        click.echo(
            f"t {st['t']:.3f} s  q1 {st['q1_m']:+.4f}  q2 {st['q2_m']:+.4f} rad  "
            f"tau {st['tau']:+.4f} N·m"
        )
    click.echo(
        f"ticks {st['ticks']}, overruns {st['overruns']}, ring drops {st['ring_drops']}, "
        f"worst wake latency {st['wake_latency_us_max']:.0f} us"
    )
    click.echo(f"log {st['log']}")


def _simple(cmd: str, doc: str) -> click.Command:
    @click.command(name=cmd, help=doc)
    @daemon_option
    def _cmd(config_path: Optional[str], socket_path: Optional[str]) -> None:
        reply = client_call(client.request, target(config_path, socket_path), cmd)
        state = reply.get("state", "ok")
        if reply.get("letting_down"):
            state = (
                f"{state}, letting the pendulum down (swing_up.let_down): zero torque "
                "and DISARMED once it rests"
            )
        click.echo(f"{cmd}: {state}{_runs(reply)}")
        _compare(config_path, reply)

    return _cmd


SIMPLE = (
    _simple(
        "arm",
        "Arm the daemon: control engages at the catch.\n\nWith arming.mode: catch, "
        "once the pendulum is held in the catch window; with arming.mode: swing_up, the "
        "loop swings it up from hanging and catches it.",
    ),
    _simple("disarm", "Disarm the daemon: zero torque, the loop keeps running."),
    _simple("stop", "Stop the daemon: zero torque, log flushed, the process exits."),
)


@click.command(name="set")
@daemon_option
@click.argument("assignments", nargs=-1, required=True, metavar="KEY.PATH=VALUE...")
def set_cmd(config_path: Optional[str], socket_path: Optional[str], assignments: List[str]) -> None:
    """Change gains, reference or limits of a running daemon.

    All the assignments are applied as one set at one tick boundary."""
    reply = client_call(
        client.request, target(config_path, socket_path), "set", set=list(assignments)
    )
    for k, v in reply["changed"].items():
        click.echo(f"set {k} = {v!r}")
    if reply.get("controller"):
        click.echo(f"controller {reply['controller']}")


@click.command(name="get")
@daemon_option
@click.argument("key", required=False, metavar="[KEY.PATH]")
def get_cmd(config_path: Optional[str], socket_path: Optional[str], key: Optional[str]) -> None:
    """Print the live config of the running daemon (or one key of it).

    The config as the daemon runs it now, its `set` changes included, as YAML."""
    reply = client_call(
        client.request, target(config_path, socket_path), "get", **({"key": key} if key else {})
    )
    click.echo(
        yaml.safe_dump(reply["value"], sort_keys=False, default_flow_style=None)
        .rstrip("\n")
        .removesuffix("\n...")
    )


def _sim(where: Any, config_path: Optional[str], socket_path: Optional[str], **fields: Any) -> None:
    """A sim request to the daemon; with no daemon running and a --config of
    the simulated board (e.g. while `hw calibrate` has the board), on the
    board's state file directly: the board outlives processes, as a rig does."""
    try:
        client.request(where, "sim", **fields)
        return
    except client.ClientError as e:
        if socket_path or not config_path or not str(e).startswith("no furuta-rt daemon"):
            raise click.ClickException(str(e)) from None
        cfg = load(config_path, full=False)
        if backends.sim_rig(cfg) is None:  # the rig lives in the daemon, or is real
            raise click.ClickException(str(e)) from None
    try:
        simcmd.apply(None, cfg, **fields)
    except SupervisorError as e:
        raise click.ClickException(str(e)) from None
    click.echo("(no daemon running: done on the simulated board's state file)")


@click.group()
def sim() -> None:
    """Act on the simulated rig of a running daemon.

    For backend.kind: sim, and for backend.kind: s626 on the simulated
    board (backend.s626.library: simulated): place, push, hold and release
    move its joints as a hand would (turn the arm for `hw calibrate`, lift
    the pendulum into the catch window after `arm`); stall is sim only."""


@sim.command(name="push")
@daemon_option
@click.option(
    "--tau-arm", type=float, default=0.0, show_default=True, help="Torque on the arm, N·m."
)
@click.option(
    "--tau-pend",
    type=float,
    default=0.0,
    show_default=True,
    help="Torque on the pendulum joint, N·m.",
)
@click.option("--seconds", type=float, default=0.1, show_default=True, help="How long, s.")
def sim_push(
    config_path: Optional[str],
    socket_path: Optional[str],
    tau_arm: float,
    tau_pend: float,
    seconds: float,
) -> None:
    """Push the simulated pendulum: an external torque for a while."""
    cfg = target(config_path, socket_path)
    _sim(cfg, config_path, socket_path, disturb=[tau_arm, tau_pend], for_s=seconds)
    click.echo(f"pushed: arm {tau_arm:g} N·m, pendulum {tau_pend:g} N·m for {seconds:g} s")


@sim.command(name="place")
@daemon_option
@click.argument("state", nargs=4, type=float, metavar="Q1 Q2 DQ1 DQ2")
def sim_place(
    config_path: Optional[str], socket_path: Optional[str], state: Sequence[float]
) -> None:
    """Put the simulated rig in a state (rad, rad/s).

    Q1 Q2 DQ1 DQ2, e.g. upright at rest: 0 0 0 0."""

    cfg = target(config_path, socket_path)
    _sim(cfg, config_path, socket_path, state=list(state))
    click.echo("placed: q1 {:g} q2 {:g} rad, dq1 {:g} dq2 {:g} rad/s".format(*state))


@sim.command(name="stall")
@daemon_option
@click.option(
    "--seconds",
    type=float,
    default=1.0,
    show_default=True,
    help="How long the next backend read blocks, s (at most 60).",
)
def sim_stall(config_path: Optional[str], socket_path: Optional[str], seconds: float) -> None:
    """Stall the real-time thread as a stuck driver would.

    Fault injection: WATCHDOG=1 stops, and under systemd WatchdogSec then
    kills the service."""
    cfg = target(config_path, socket_path)
    client_call(client.request, cfg, "sim", stall_s=seconds)
    click.echo(f"stalled: the next tick blocks for {seconds:g} s")


@sim.command(name="hold")
@daemon_option
@click.option("--q1", type=float, default=None, help="Hold the arm here, rad.")
@click.option("--q2", type=float, default=None, help="Hold the pendulum here, rad (0 = upright).")
def sim_hold(
    config_path: Optional[str],
    socket_path: Optional[str],
    q1: Optional[float],
    q2: Optional[float],
) -> None:
    """Hold joints of the simulated rig at rest, as a hand would.

    Until `sim release`.  E.g. after `arm`: `sim hold --q2 0` holds the pendulum upright in the
    catch window; `sim release` lets go and the controller takes it."""
    if q1 is None and q2 is None:
        raise click.UsageError("give --q1 and/or --q2 (rad): the joints to hold")
    cfg = target(config_path, socket_path)
    _sim(cfg, config_path, socket_path, hold=[q1, q2])
    held = [f"{n} at {v:g} rad" for n, v in (("arm", q1), ("pendulum", q2)) if v is not None]
    click.echo("holding: " + ", ".join(held) + " (at rest; `sim release` lets go)")


@sim.command(name="release")
@daemon_option
def sim_release(config_path: Optional[str], socket_path: Optional[str]) -> None:
    """Let go of the joints `sim hold` holds."""
    cfg = target(config_path, socket_path)
    _sim(cfg, config_path, socket_path, release=True)
    click.echo("released: both joints move freely")
