"""``furuta-rt log``: list run logs, dump one, or watch a running daemon."""

from __future__ import annotations

from typing import Any, Dict, Optional

import click

from furuta_rt import outfiles
from furuta_rt.cli import logstudy, logtiming
from furuta_rt.cli.common import (
    client_call,
    force_option,
    log_dir_of,
    output_path,
    runtime_errors,
    target,
)
from furuta_rt.engine import logs
from furuta_rt.runtime import client, exports


@click.group()
def log() -> None:
    """Run logs: list them, dump one, or watch a running daemon."""


@log.command(name="ls")
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="The config whose log directory to list (default: the default one).",
)
def log_ls(config_path: Optional[str]) -> None:
    """List the runs in the log directory."""
    d = log_dir_of(config_path)
    try:
        # block by block (engine/logs.summary_row): furuta_rt.data holds a run
        # whole, and a day-long log must list in little memory
        runs = logs.list_runs(d)
    except logs.LogError as e:
        raise click.ClickException(str(e)) from None
    if not runs:
        click.echo(f"no runs in {d}")
        return
    rows = [logs.SUMMARY_COLUMNS] + [logs.summary_row(p) for p in runs]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    right = {logs.SUMMARY_COLUMNS.index("RECORDS"), logs.SUMMARY_COLUMNS.index("LENGTH")}
    for r in rows:
        cells = [
            c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))
        ]
        click.echo("  ".join(cells + [r[-1]]))


@log.command(name="dump")
@click.argument("run_name", required=False, metavar="[RUN]")
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="The config whose log directory (or daemon, with --live) to use.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "npz", "json", "mcap", "mat"]),
    default="csv",
    show_default=True,
    help="csv (a header row, one row per tick; units and metadata in # lines), json "
    "(with --follow: JSON lines), npz (one array per column; needs --out), "
    "mcap (Foxglove, PlotJuggler) or mat (MATLAB v5); mcap and mat need the "
    "[export] extra.",
)
@click.option(
    "--from",
    "t_from",
    type=float,
    default=None,
    help="From this trajectory time, s (t = 0 before control engages).",
)
@click.option("--to", "t_to", type=float, default=None, help="Up to this trajectory time, s.")
@click.option(
    "--engagement",
    type=int,
    default=None,
    help="Only the N-th engagement (1 = first, -1 = last): t restarts at 0 at each.",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write here instead of standard output (npz needs it; .npz is appended if missing).",
)
@force_option
@click.option("--live", is_flag=True, help="Read the ring of the running daemon instead.")
@click.option(
    "--socket",
    "socket_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="With --live: the daemon's control socket (default: the runtime "
    "directory's, or that of --config).",
)
@click.option(
    "--seconds",
    type=float,
    default=5.0,
    show_default=True,
    help="With --live: how long to watch, s.",
)
@click.option(
    "--follow",
    is_flag=True,
    help="With --live: stream rows as they arrive (csv, or json as JSON lines) until "
    "interrupted or the daemon stops.",
)
def log_dump(
    run_name: Optional[str],
    config_path: Optional[str],
    fmt: str,
    t_from: Optional[float],
    t_to: Optional[float],
    engagement: Optional[int],
    out_path: Optional[str],
    live: bool,
    seconds: float,
    force: bool,
    socket_path: Optional[str],
    follow: bool = False,
) -> None:
    """Dump a run (csv, npz, json, mcap, mat), or watch the daemon.

    The daemon's ring is read with --live.

    RUN is a name from `log ls`, a unique part of it, `latest`, or a path."""
    import io

    import numpy as np

    if fmt in ("npz", "mcap", "mat") and not out_path:
        raise click.UsageError(f"--format {fmt} needs --out PATH")
    out = output_path(
        out_path, force, "--out", suffix={"npz": ".npz", "mcap": ".mcap", "mat": ".mat"}.get(fmt)
    )
    meta: Dict[str, Any] = {}
    if follow:
        logstudy.dump_follow(config_path, fmt, None if out is None else str(out), live)
        return
    if live:
        cfg = target(config_path, socket_path)
        chunks, lost = [], 0
        for recs, n_lost in client_call(lambda: list(client.live_records(cfg, seconds))):
            chunks.append(recs)
            lost += n_lost
        recs = np.concatenate(chunks) if chunks else np.zeros(0, dtype=logs.RECORD_DTYPE)
        if lost:
            click.echo(
                f"warning: {lost} records were overwritten before they could be read", err=True
            )
        # the daemon's live config (the target may be only its socket)
        live_cfg = client_call(client.request, cfg, "get").get("value", {})
        meta = {"source": "live", "lost": lost, "header": {"config": live_cfg}}
    else:
        if not run_name:
            raise click.UsageError("give a RUN (see `furuta-rt log ls`) or --live")
        try:
            path = logs.find_run(log_dir_of(config_path), run_name)
        except logs.LogError as e:
            raise click.ClickException(str(e)) from None
        # read block by block, never whole (furuta_rt/runtime/logexport.py)
        logstudy.dump_run_streamed(path, fmt, out, t_from, t_to, engagement)
        return
    n_rec = len(logs.engagements(recs))
    if engagement is not None:
        n_ev = sum(1 for e in meta.get("events", []) if e.get("event") == "engage")
        if meta.get("events") is not None and n_ev != n_rec:
            click.echo(
                f"warning: the run's events show {n_ev} engagements but its records "
                f"{n_rec} (the ring dropped records); --engagement counts the records",
                err=True,
            )
        try:
            recs = logs.select_engagement(recs, engagement)
        except logs.LogError as e:
            raise click.UsageError(f"--engagement {engagement}: {e}") from None
    elif (t_from is not None or t_to is not None) and n_rec > 1:
        click.echo(
            f"warning: this run engaged {n_rec} times and t "
            "restarts at each; --engagement N selects one",
            err=True,
        )
    recs = logs.select(recs, t_from, t_to)
    if fmt == "npz":
        assert out is not None
        with runtime_errors("--out"), outfiles.atomic_path(out) as tmp:
            logs.write_npz(
                tmp,
                recs,
                meta.get("header", {}).get("config", {}),
                {"dump": {k: v for k, v in meta.items() if k != "header"}},
            )
        click.echo(f"{len(recs)} records -> {out}", err=True)
        return
    if fmt in ("mcap", "mat"):
        assert out is not None
        logstudy.dump_binary(fmt, out, recs, meta)  # the name checked: NAME.mcap, NAME.mat
        return
    buf = io.StringIO()
    if fmt == "csv":
        exports.to_csv(recs, buf, meta)
    else:
        exports.to_json(recs, {k: v for k, v in meta.items()}, buf)
    if out:
        with runtime_errors("--out"):
            outfiles.write_text(out, buf.getvalue())
        click.echo(f"{len(recs)} records -> {out}", err=True)
    else:
        click.echo(buf.getvalue(), nl=False)


for _cmd in (logstudy.log_summary, logstudy.log_plot, logstudy.log_compare, logtiming.log_timing):
    log.add_command(_cmd)
