"""``furuta-rt hw isolate``: give the loop's CPU to the loop (root), and undo it.

A setting of the whole machine (furuta_rt/runtime/isolate.py says what moves
and why), so it is a command of its own, run by root before the daemon
(the unit's ``ExecStartPre=+``) and undone after it (``ExecStopPost=+``),
never something a run does behind the operator's back.  What it changed is
kept in a state file, so ``--undo`` puts back exactly that, and a second
``isolate`` is refused instead of saving the isolated state as the
"before"."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import List, Optional

import click

from furuta_rt.cli.common import LAYERED, LAYERED_HELP, load, set_option
from furuta_rt.runtime import isolate as iso

#: in /run (gone at reboot, as the setting is), not in the unit's
#: RuntimeDirectory, which systemd may remove before ExecStopPost runs
STATE = "/run/furuta-rt-isolate.json"


@click.command(name="isolate")
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    help="Take the CPU from this config's loop.cpu." + LAYERED_HELP,
    **LAYERED,
)
@set_option
@click.option("--cpu", type=int, default=None, help="The loop's CPU (beats --config).")
@click.option("--undo", is_flag=True, help="Put back what the last isolate changed.")
@click.option(
    "--state",
    "state_path",
    type=click.Path(dir_okay=False),
    default=STATE,
    show_default=True,
    help="Where isolate keeps what it changed, for --undo.",
)
def isolate(
    config_path: Optional[str],
    sets: List[str],
    cpu: Optional[int],
    undo: bool,
    state_path: str,
) -> None:
    """Give the loop's CPU to the loop (root), or --undo it.

    The kernel's unbound workqueues go on it and the movable kernel threads
    off it: a link rig's tty worker then runs as soon as the tick sleeps
    (docs/link-protocol.md, "Timing").

    Writes what it changed to --state; `--undo` puts it back.  Threads bound
    to one CPU (ksoftirqd/N, kworker/N:*) cannot move and stay; those the
    kernel refused to move are listed."""
    state = Path(state_path)
    if undo:
        _undo(state)
        return
    if cpu is None:
        if config_path is None:
            raise click.UsageError("hw isolate: give --cpu N or --config FILE (its loop.cpu)")
        cpu = load(config_path, sets, full=False).loop.cpu
        if cpu < 0:
            raise click.UsageError(
                "hw isolate: loop.cpu is -1 (the loop is not pinned): set loop.cpu "
                "in the config or give --cpu N"
            )
    ncpu = cpu_count()
    if not 0 <= cpu < ncpu:
        raise click.UsageError(f"hw isolate: --cpu {cpu}: this machine has CPUs 0-{ncpu - 1}")
    if ncpu < 2:
        raise click.UsageError("hw isolate: this machine has one CPU; nothing can move off it")
    if state.exists():
        raise click.ClickException(
            f"{state} exists: the machine is isolated already (run `furuta-rt hw "
            "isolate --undo` first; a second isolate would save the isolated state as the old one)"
        )
    try:
        saved = iso.isolate(cpu)
    except iso.IsolateError as e:
        raise click.ClickException(str(e)) from None
    try:  # whole or not at all: a half-written state file would undo nothing
        tmp = state.with_name(state.name + ".tmp")
        tmp.write_text(saved.to_json() + "\n")
        os.replace(tmp, state)
    except OSError as e:
        try:
            iso.restore(saved)
        except OSError:
            raise click.ClickException(
                f"cannot write {state} ({e.strerror}), nor undo: the workqueue mask was "
                f"{saved.workqueue_mask}; write it back to /sys/devices/virtual/workqueue/cpumask"
            ) from None
        raise click.ClickException(
            f"cannot write {state} ({e.strerror}): nothing left changed; give --state PATH"
        ) from None
    click.echo(json.dumps(iso.summary(saved)))


def cpu_count() -> int:
    """The CPUs this machine has (a function, so tests can give it some)."""
    return os.cpu_count() or 1


def _undo(state: Path) -> None:
    try:
        saved = iso.Saved.from_json(state.read_text())
    except FileNotFoundError:
        raise click.ClickException(f"{state} does not exist: nothing to undo") from None
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise click.ClickException(f"cannot read {state} ({e}): undo by hand") from None
    try:
        back = iso.restore(saved)
    except OSError as e:
        raise click.ClickException(
            f"cannot put the workqueue mask back ({e.strerror}): run as root"
        ) from None
    try:
        state.unlink()
    except OSError as e:
        raise click.ClickException(
            f"put back, but cannot remove {state} ({e.strerror}): remove it by hand"
        ) from None
    click.echo(json.dumps({"workqueue_mask": saved.workqueue_mask, "kernel_threads_back": back}))
