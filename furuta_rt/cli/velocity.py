"""``furuta-rt velocity compare RUN``: replay a logged run's measured positions
through every velocity estimate of the C core and print each one's noise
and lag (docs/velocity.md)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import click
import numpy as np

from furuta_rt import config as cfgmod
from furuta_rt.cli.logs import log_dir_of
from furuta_rt.core import RECORD_DTYPE
from furuta_rt.engine import logs
from furuta_rt.study import velocity_replay


@click.group()
def velocity() -> None:
    """Velocity estimates: compare them offline on a logged run."""


def _load_run(run: str, config_path: Optional[str]) -> Tuple[np.ndarray, Dict[str, Any], str]:
    """(records, the run's config, where): a run log (.frlog, from the log
    directory too, as `log dump` finds it) or an npz of `run --log`."""

    p = Path(run)
    if p.suffix == ".npz" and p.is_file():
        try:
            z = logs.read_npz(p)
        except (OSError, ValueError, KeyError) as e:
            raise click.ClickException(f"{p}: not a furuta-rt npz log ({e})") from None
        missing = [
            c
            for c in ("tick", "t", "q1", "q2", "q1_m", "q2_m", "tau", "dq1_est", "dq2_est")
            if c not in z
        ]
        if missing:
            raise click.ClickException(f"{p}: lacks the columns {', '.join(missing)}")
        n = len(z["tick"])
        recs = np.zeros(n, dtype=RECORD_DTYPE)
        for name in RECORD_DTYPE.names or ():
            if name in z:
                recs[name] = z[name]
        return recs, z["meta"].get("config", {}), str(p)
    try:
        path = logs.find_run(log_dir_of(config_path), run)
        rl = logs.read_run(path)
    except logs.LogError as e:
        raise click.ClickException(str(e)) from None
    if rl.truncated_at is not None:
        click.echo(
            f"warning: {path} ends in an incomplete block at byte offset "
            f"{rl.truncated_at}; the {len(rl.records)} records before it are used",
            err=True,
        )
    return rl.records, rl.header.get("config", {}), str(path)


@velocity.command(name="compare")
@click.argument("run", metavar="RUN")
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="The config whose log directory holds RUN (default: the default one).",
)
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="KEY.PATH=VALUE",
    help="Override a value of the run's config for the replay (e.g. "
    "velocity.kalman.process_noise=[300, 300]); repeatable.",
)
@click.option(
    "--from", "t_from", type=float, default=None, help="Compare from this trajectory time, s."
)
@click.option("--to", "t_to", type=float, default=None, help="Up to this trajectory time, s.")
@click.option(
    "--reference-ms",
    type=float,
    default=25.0,
    show_default=True,
    help="Half width of the zero-phase reference fit, ms.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the figures as JSON.")
def compare(
    run: str,
    config_path: Optional[str],
    sets: Sequence[str],
    t_from: Optional[float],
    t_to: Optional[float],
    reference_ms: float,
    as_json: bool,
) -> None:
    """Replay RUN (a name from `log ls`, a unique part of it, `latest`, or a
    path to a run log or to the npz of `run --log`) through each velocity
    estimate: eq. (60), the filtered one, and the Kalman filter with each of
    its models; print each one's noise and lag against the smoothest
    estimate (a zero-phase fit of the measured positions) and, on the
    simulated rig, against the true velocity."""
    recs, raw_cfg, where = _load_run(run, config_path)
    if len(recs) < 10:
        raise click.ClickException(f"{where}: {len(recs)} records; too few to compare")
    if not reference_ms > 0:
        raise click.UsageError(f"--reference-ms: got {reference_ms}; allowed: > 0")
    try:
        raw: Dict[str, Any] = dict(raw_cfg)
        for s in sets:
            cfgmod.apply_override(raw, s)
        cfg = cfgmod.validate(raw, source=where)
    except cfgmod.ConfigError as e:
        raise click.UsageError(f"config error: {e}") from None
    res = velocity_replay.compare(recs, cfg, t_from, t_to, reference_ms * 1e-3)
    res["run"] = where
    if as_json:
        click.echo(json.dumps(res, default=float))
        return
    click.echo(f"{where}:")
    click.echo(velocity_replay.format_table(res))


def commands() -> List[click.Command]:
    return [velocity]
