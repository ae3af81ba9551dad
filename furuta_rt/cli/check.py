"""``furuta-rt check``, ``safe-off`` and ``hw`` (look at the board without
moving anything)."""

from __future__ import annotations

import json
import sys
from typing import Any, Dict, List

import click

from furuta_rt import config as cfgmod
from furuta_rt.cli.common import (
    HINT,
    config_option,
    hint_for,
    load,
    set_option,
)
from furuta_rt.config import budget
from furuta_rt.core import CoreError
from furuta_rt.engine import checks
from furuta_rt.hw import backends


@click.command()
@config_option
@set_option
@click.option(
    "--json", "as_json", is_flag=True, help="Print the findings and tuning checks as JSON."
)
def check(config_path: str, sets: List[str], as_json: bool) -> None:
    """Validate a config, every problem at once; check tuning.

    Lists every problem, not just the first, the tuning checks of the
    configured controller and an estimate of what a run costs."""

    try:
        cfg, errors, found = checks.check_files(config_path, sets)
    except cfgmod.ConfigError as e:
        raise click.UsageError(f"config error: {e}\n{hint_for(e)}") from None
    paths = cfgmod.override_paths(sets)
    errs = [str(x) for x in errors] + [
        str(cfgmod.blame(f.as_error(config_path), paths)) for f in found if f.level == "error"
    ]
    warns = [str(f) for f in found if f.level == "warning"]
    tuning: Dict[str, Any] = {}
    estimate: Dict[str, Any] = {}
    if cfg is not None and not errors:
        tuning = checks.tuning_for_check(cfg, found)
        estimate = budget.estimate(cfg, backends.plant_substeps(cfg))
    if as_json:
        click.echo(
            json.dumps(
                {
                    "ok": not errs,
                    "errors": errs,
                    "warnings": warns,
                    "tuning": tuning,
                    "estimate": estimate,
                },
                indent=2,
                default=str,
            )
        )
    else:
        for msg in errs:
            click.echo(f"error: {msg}")
        for w in warns:
            click.echo(w)
        for line in tuning.get("verdicts", []):
            click.echo(f"tuning: {line}")
        if estimate:
            click.echo(
                f"estimate: {estimate['ticks']} ticks, records "
                f"{estimate['record_bytes'] / 2**20:.1f} MiB, ring "
                f"{estimate['ring_bytes'] / 2**20:.1f} MiB, free-run about "
                f"{estimate['free_run_s']:.2g} s"
            )
        if not errs:
            click.echo(f"{config_path}: ok")
    if errs:
        sys.exit(2)


@click.command(name="safe-off")
@config_option
@set_option
def safe_off(config_path: str, sets: List[str]) -> None:
    """Write zero torque through the backend; nothing else.

    Opens the backend and writes zero torque (systemd's ExecStopPost)."""
    cfg = load(config_path, sets, full=False)
    try:
        be = backends.open_backend(cfg, calibrated=False)  # zero needs no calibration
        be.safe_off()
    except Exception as e:  # every failure here must be loud
        raise click.ClickException(f"safe-off failed: {e}") from None
    click.echo(f"safe-off: zero torque written ({cfg.backend.kind} backend)")


@click.group()
def hw() -> None:
    """The board (probe, calibrate) and the host (isolate)."""


@hw.command(name="probe")
@config_option
@set_option
@click.option(
    "--seconds",
    type=float,
    default=3.0,
    show_default=True,
    help="How long to read the encoders, s.",
)
def hw_probe(config_path: str, sets: List[str], seconds: float) -> None:
    """Read the board's encoders; write zero torque, never more.

    Opens the board, lists its subdevices, reads both encoders (counts and
    degrees) for a few seconds, writes zero torque.  Never applies torque."""
    cfg = load(config_path, sets, full=False)
    kind = backends.of(cfg)
    if kind.probe is None:
        with_probe = [k.name for k in backends.registry().values() if k.probe is not None]
        raise click.UsageError(
            f"hw probe: backend.kind {kind.name} has no probe (one of: {', '.join(with_probe)})"
        )
    for f in kind.probe_errors(cfg):  # the probe is how a rig gets calibrated
        raise click.UsageError(f"config error: {f.as_error(config_path)}\n{HINT}")
    try:
        kind.probe(cfg, seconds, click.echo)
    except (CoreError, OSError, ValueError) as e:
        raise click.ClickException(str(e)) from None
