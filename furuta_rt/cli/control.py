"""The control commands: status, arm, disarm, stop, set, and sim (act on the
simulated rig of a running daemon)."""
from __future__ import annotations

import json
from typing import List, Sequence

import click

from furuta_rt.cli.common import (
    client_call,
    config_option,
    load,
)
from furuta_rt.runtime import client


@click.command()
@config_option
@click.option("--json", "as_json", is_flag=True, help="Print the status as JSON.")
def status(config_path: str, as_json: bool) -> None:
    """Show the state of the daemon that uses this config."""

    cfg = load(config_path, full=False)
    st = client_call(client.status, cfg)
    if as_json:
        click.echo(json.dumps(st, indent=2))
        return
    click.echo(f"state {st['state']} (loop {st['loop_state']}), controller {st['controller']}"
               + (f", tripped: {st['trip_cause']}" if st["state"] == "TRIPPED" else ""))
    if st.get("output_unknown"):
        click.echo("OUTPUT UNKNOWN: zero torque could not be written (device gone or I/O "
                   "failing); the amplifier may still drive the motor: cut its power or "
                   "enable (docs/safety.md)")
    if st.get("loop_stalled"):
        click.echo(f"STALLED: the real-time loop has not ticked for {st['stalled_s']:.2f} s "
                   f"(tick {st['ticks']}); the torque last written is held")
    if st.get("log_incomplete"):
        click.echo(f"LOG INCOMPLETE: {st['log_dropped_blocks']} blocks lost "
                   f"({st.get('log_refused_blocks', 0)} refused by the disk): "
                   f"{st.get('log_error') or 'the disk is too slow'}")
    if "t" in st:
        click.echo(f"t {st['t']:.3f} s  q1 {st['q1_m']:+.4f}  q2 {st['q2_m']:+.4f} rad  "
                   f"tau {st['tau']:+.4f} N·m")
    click.echo(f"ticks {st['ticks']}, overruns {st['overruns']}, ring drops {st['ring_drops']}, "
               f"worst wake latency {st['wake_latency_us_max']:.0f} us")
    click.echo(f"log {st['log']}")


def _simple(cmd: str, doc: str) -> click.Command:
    @click.command(name=cmd, help=doc)
    @config_option
    def _cmd(config_path: str) -> None:

        cfg = load(config_path, full=False)
        reply = client_call(client.request, cfg, cmd)
        click.echo(f"{cmd}: {reply.get('state', 'ok')}")

    return _cmd


SIMPLE = (
    _simple("arm", "Arm the daemon: control engages once the catch window holds."),
    _simple("disarm", "Disarm the daemon: zero torque, the loop keeps running."),
    _simple("stop", "Stop the daemon: zero torque, log flushed, the process exits."),
)


@click.command(name="set")
@config_option
@click.argument("assignments", nargs=-1, required=True, metavar="KEY.PATH=VALUE...")
def set_cmd(config_path: str, assignments: List[str]) -> None:
    """Change gains, the reference or limits of a running daemon, as one set."""
    cfg = load(config_path, full=False)
    reply = client_call(client.request, cfg, "set", set=list(assignments))
    for k, v in reply["changed"].items():
        click.echo(f"set {k} = {v!r}")


@click.group()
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
    cfg = load(config_path, full=False)
    client_call(client.request, cfg, "sim", disturb=[tau_arm, tau_pend], for_s=seconds)
    click.echo(f"pushed: arm {tau_arm:g} N·m, pendulum {tau_pend:g} N·m for {seconds:g} s")


@sim.command(name="place")
@config_option
@click.argument("state", nargs=4, type=float, metavar="Q1 Q2 DQ1 DQ2")
def sim_place(config_path: str, state: Sequence[float]) -> None:
    """Put the simulated rig in a state (rad, rad/s), e.g. upright: 0 0 0 0."""

    cfg = load(config_path, full=False)
    client_call(client.request, cfg, "sim", state=list(state))
    click.echo("placed: q1 {:g} q2 {:g} rad, dq1 {:g} dq2 {:g} rad/s".format(*state))


@sim.command(name="stall")
@config_option
@click.option("--seconds", type=float, default=1.0, show_default=True,
              help="How long the next backend read blocks, s (at most 60).")
def sim_stall(config_path: str, seconds: float) -> None:
    """Stall the real-time thread as a stuck driver would (fault injection:
    WATCHDOG=1 stops, and under systemd WatchdogSec then kills the service)."""
    cfg = load(config_path, full=False)
    client_call(client.request, cfg, "sim", stall_s=seconds)
    click.echo(f"stalled: the next tick blocks for {seconds:g} s")
