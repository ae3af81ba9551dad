"""``furuta-rt log timing RUN``: the loop's timing histograms of a run
(wake latency, compute time, the I/O round trip where the backend has one),
printed and plotted into one PNG."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, Optional

import click

from furuta_rt import data
from furuta_rt.cli.common import json_safe, log_dir_of
from furuta_rt.engine import logs
from furuta_rt.hw import backends
from furuta_rt.runtime import timing


@click.command("timing")
@click.argument("run_name", metavar="RUN")
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="The config whose log directory to use.",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="The PNG (default: RUN's name with -timing.png, here).",
)
@click.option("--no-plot", is_flag=True, help="Print only.")
@click.option("--json", "as_json", is_flag=True, help="Print the timing section as JSON.")
def log_timing(
    run_name: str, config_path: Optional[str], out_path: Optional[str], no_plot: bool, as_json: bool
) -> None:
    """The loop's timing histograms of a run: print them, plot one PNG.

    The histograms the loop counted are in the run's stop event; a run
    without them (killed, or logged by an older version) gets them from its
    records (wake latency and compute time only)."""
    try:
        run = data.open_run(run_name, log_dir_of(config_path))
    except logs.LogError as e:
        raise click.ClickException(str(e)) from None
    t, source = timing.of_run(run.events, run.records)
    if as_json:
        click.echo(json.dumps(json_safe({"source": source, **t}), indent=2))
    else:
        click.echo(
            f"{run.path.name}: "
            + (
                "the loop's histograms"
                if source == "loop"
                else "from the records (the run has no stop event with the loop's histograms)"
            )
        )
        click.echo(timing.format_table(t))
        note = _io_note(run.config, t, source)
        if note:
            click.echo(note)
    if no_plot:
        return
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise click.ClickException("plots need matplotlib: pip install 'furuta-rt[plot]'") from None
    out = out_path or f"{Path(run.path).stem}-timing.png"
    timing.plot(t, out, title=run.path.name)
    click.echo(out, err=as_json)


def _io_note(cfg: Any, t: Dict[str, Any], source: str) -> Optional[str]:
    """Why a run has no I/O round trip: its backend does no timed I/O (its
    unit says so), or the run has only its records, which do not hold it."""
    if "io_round_trip_us" in t:
        return None
    kind = ((cfg or {}).get("backend") or {}).get("kind")
    if kind not in backends.registry():
        return None
    if not backends.get(kind).timed_io:
        return f"io_round_trip: none (backend {kind} does no I/O the loop times)"
    if source == "records":
        return "io_round_trip: the records do not hold it (only the loop's histograms do)"
    return "io_round_trip: none timed (the loop ran no tick)"
