"""``furuta-rt log summary|plot|compare`` and the helpers of ``log dump``'s
new formats (mcap, mat) and ``--follow``: click commands only.

Registered in :mod:`furuta_rt.cli` with ``log.add_command(...)``.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import click

from furuta_rt import data, outfiles
from furuta_rt.cli.common import (
    LAYERED,
    LAYERED_HELP,
    client_call,
    force_option,
    format_indexes,
    json_safe,
    load,
    log_dir_of,
    output_path,
    runtime_errors,
)
from furuta_rt.engine import logs, logstream
from furuta_rt.runtime import exports, logexport
from furuta_rt.study import logstudy as study_ls

__all__ = ["log_summary", "log_plot", "log_compare", "dump_follow", "dump_binary", "report_own"]

window_option = click.option(
    "--window",
    "window",
    type=float,
    nargs=2,
    default=None,
    metavar="T1 T2",
    help="Index window [t1, t2] in s of trajectory time (default: the run's experiment.window_s).",
)
config_option = click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    help="The config whose log directory to use." + LAYERED_HELP,
    **LAYERED,
)


def _read(config_path: Optional[str], run_name: str) -> Any:

    try:
        run = data.open_run(run_name, log_dir_of(config_path)).log
    except logs.LogError as e:
        raise click.ClickException(str(e)) from None
    if run.truncated_at is not None:
        click.echo(
            f"warning: {run.path} ends in an incomplete block at byte offset "
            f"{run.truncated_at}; the records before it are used",
            err=True,
        )
    return run


def _studies(
    config_path: Optional[str],
    runs: Sequence[str],
    engagement: Optional[int],
    window: Optional[Tuple[float, float]],
) -> List[Any]:

    out = []
    for name in runs:
        run = _read(config_path, name)
        try:
            if engagement is None:
                found = study_ls.engagements(run, window)
                if not found:
                    raise logs.LogError(f"{run.path}: control never engaged in this run")
                out += found
            else:
                out.append(study_ls.study_of(run, engagement, window))
        except (logs.LogError, KeyError) as e:
            raise click.ClickException(str(e)) from None
    return out


def _need_matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise click.ClickException("plots need matplotlib: pip install 'furuta-rt[plot]'") from None


@click.command("summary")
@click.argument("run_name", metavar="RUN")
@config_option
@window_option
@click.option(
    "--engagement",
    type=int,
    default=None,
    help="Only the N-th engagement (1 = first, -1 = last); default: each.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the indexes as JSON (a list).")
def log_summary(
    run_name: str,
    config_path: Optional[str],
    window: Optional[Tuple[float, float]],
    engagement: Optional[int],
    as_json: bool,
) -> None:
    """The paper's indexes of a run, per engagement.

    t restarts at each engagement."""

    studies = _studies(config_path, [run_name], engagement, window)
    rows = study_ls.summary_rows(studies)
    if as_json:
        click.echo(json.dumps(json_safe(rows), indent=2))
        return
    for s, r in zip(studies, rows):
        down = f" (then a let-down of {s.let_down_s:.3f} s, not counted)" if s.let_down_s else ""
        click.echo(
            f"{s.source}: engagement {s.engagement}, {r['controller']}, engaged for "
            f"{r['engaged_s']:.3f} s{down}, {r['end']}"
        )
        if s.note:
            click.echo(f"  {s.note}")
            continue
        click.echo(format_indexes({**s.indexes, "positions": r["positions"]}))


@click.command("plot")
@click.argument("run_name", metavar="RUN")
@config_option
@window_option
@click.option(
    "--engagement",
    type=int,
    default=1,
    show_default=True,
    help="Which engagement (1 = first, -1 = last).",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Image file (.png, .pdf, .svg); default: RUN's name with .png, here.",
)
@force_option
def log_plot(
    run_name: str,
    config_path: Optional[str],
    window: Optional[Tuple[float, float]],
    engagement: int,
    out_path: Optional[str],
    force: bool,
) -> None:
    """The paper's figure layout for one run: q1 and q_d1, q2, e1, τ."""
    _need_matplotlib()
    if out_path:
        output_path(out_path, force, "--out")  # before reading the run
    (s,) = _studies(config_path, [run_name], engagement, window)
    out = output_path(out_path or f"{Path(s.source).stem}.png", force, "--out")
    assert out is not None
    with outfiles.atomic_path(out) as tmp:
        study_ls.plot_runs([s], tmp, title=f"{Path(s.source).name}, engagement {s.engagement}")
    click.echo(str(out))


@click.command("compare")
@click.argument("run_names", nargs=-1, required=True, metavar="RUN RUN...")
@config_option
@window_option
@click.option(
    "--engagement",
    type=int,
    default=1,
    show_default=True,
    help="Which engagement of each run (1 = first, -1 = last).",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also draw the runs overlaid into this image file.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the indexes as JSON (a list).")
@force_option
def log_compare(
    run_names: Sequence[str],
    config_path: Optional[str],
    window: Optional[Tuple[float, float]],
    engagement: int,
    out_path: Optional[str],
    as_json: bool,
    force: bool,
) -> None:
    """The indexes of several runs side by side.

    With --out, their plots overlaid."""
    out = output_path(out_path, force, "--out")  # before any work

    studies = _studies(config_path, run_names, engagement, window)
    for s in studies:
        s.label = Path(s.source).stem
    rows = study_ls.summary_rows(studies)
    if as_json:
        click.echo(json.dumps(json_safe(rows), indent=2))
    else:
        click.echo(study_ls.side_by_side(rows))
    if out is not None:
        _need_matplotlib()
        with outfiles.atomic_path(out) as tmp:
            study_ls.plot_runs(studies, tmp)
        click.echo(str(out), err=as_json)


# ---- report for one's own runs ------------------------------------------------------


def report_own(
    out_dir: str,
    config_paths: Sequence[str],
    log_runs: Sequence[str],
    log_config: Optional[str] = None,
) -> None:
    """`report --config CFG... --from-logs RUN...`: the paper's tables and
    figures for one's own experiments."""
    studies = []
    for p in config_paths:
        cfg = load(p)
        try:
            studies.append(study_ls.study_of_config(cfg, Path(p).stem))
        except ValueError as e:
            raise click.UsageError(str(e)) from None
    if log_runs:
        found = _studies(log_config, log_runs, None, None)
        for s in found:
            if not s.label.startswith(Path(s.source).stem):
                s.label = Path(s.source).stem
        studies += found
    paths = study_ls.write_own_report(out_dir, studies)
    for written in paths.values():
        click.echo(str(written))


# ---- log dump helpers ------------------------------------------------------------------


def dump_binary(fmt: str, out_path: Path, recs: Any, meta: Dict[str, Any]) -> None:
    """`log dump --live --format mcap|mat`: records in memory (seconds of the ring)."""
    writer = exports.write_mcap if fmt == "mcap" else exports.write_mat
    _write_binary(fmt, out_path, lambda tmp: writer(str(tmp), recs, meta))
    click.echo(f"{len(recs)} records -> {out_path}", err=True)


def _write_binary(fmt: str, out_path: Path, write: Callable[[Path], Any]) -> Any:
    try:
        with outfiles.atomic_path(out_path) as tmp:  # a link there replaced, not followed
            return write(tmp)
    except ImportError as e:
        raise click.ClickException(
            f"--format {fmt} needs the [export] extra ({e.name} is "
            "missing): pip install 'furuta-rt[export]'"
        ) from None


STOP = (signal.SIGINT, signal.SIGTERM)


def _open_new(path: str) -> int:
    """Open an output for writing without following a link at its name."""
    try:
        return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o666)
    except OSError as e:
        raise click.UsageError(f"--out {path}: cannot open it ({e.strerror})") from None


def dump_follow(config_path: Optional[str], fmt: str, out_path: Optional[str], live: bool) -> None:

    if not live or not config_path:
        raise click.UsageError(
            "--follow needs --live --config FILE (it follows the running daemon)"
        )
    if fmt not in ("csv", "json"):
        raise click.UsageError("--follow writes csv or json (JSON lines)")
    cfg = load(config_path, full=False)
    # checked by the caller (exists: --force); never opened through a link
    out = os.fdopen(_open_new(out_path), "w") if out_path else sys.stdout
    # Ctrl-C and SIGTERM end the stream at its next poll: a flag the loop
    # reads, not a KeyboardInterrupt raised wherever the signal lands (the
    # follower did not exit on SIGINT in 2 fresh-clone runs; where the
    # exception went was not pinned down)
    stopped: List[int] = []
    old = {s: signal.signal(s, lambda n, _f: stopped.append(n)) for s in STOP}
    try:
        lost = client_call(
            exports.follow,
            cfg,
            fmt,
            out,
            warn=lambda m: click.echo(f"warning: {m}", err=True),
            stop=lambda: bool(stopped),
        )
        if lost:
            click.echo(f"warning: {lost} records in all were lost", err=True)
    except KeyboardInterrupt:
        pass
    except BrokenPipeError:  # the reader (head, a pipe) went away
        try:
            sys.stdout = open("/dev/null", "w")
        except OSError:
            pass
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        if out_path:
            out.close()


def dump_run_streamed(
    path: Path,
    fmt: str,
    out: Optional[Path],
    t_from: Optional[float],
    t_to: Optional[float],
    engagement: Optional[int],
) -> None:
    """`log dump RUN`: the run read block by block (furuta_rt/runtime/logexport.py),
    never whole, in every format; a MemoryError is a message."""
    try:
        st = logstream.open_run(path, logs.LogError, logs.NAMES)
        sel = logexport.Selection(st, engagement, t_from, t_to)
    except logs.LogError as e:
        if engagement is not None and str(e).startswith("no engagement"):
            raise click.UsageError(f"--engagement {engagement}: {e}") from None
        raise click.ClickException(str(e)) from None
    if st.truncated_at is not None:
        click.echo(
            f"warning: {path} ends in an incomplete block at byte offset "
            f"{st.truncated_at} (the writer was killed?); the "
            f"{sel.n_records} complete records before it are dumped",
            err=True,
        )
    if not st.header_verified:
        click.echo(
            f"warning: {path} is a log of before the header checksum (FRLOG1): "
            "its header cannot be checked for edits",
            err=True,
        )
    n_ev = sum(1 for e in sel.events if e.get("event") == "engage")
    if engagement is not None and n_ev != sel.n_engagements:
        click.echo(
            f"warning: the run's events show {n_ev} engagements but its records "
            f"{sel.n_engagements} (the ring dropped records); --engagement counts the records",
            err=True,
        )
    elif engagement is None and (t_from is not None or t_to is not None) and sel.n_engagements > 1:
        click.echo(
            f"warning: this run engaged {sel.n_engagements} times and t "
            "restarts at each; --engagement N selects one",
            err=True,
        )
    meta: Dict[str, Any] = {"source": str(path), "header": st.header, "events": sel.events}
    try:
        with runtime_errors("--out"):
            if fmt == "npz":
                assert out is not None
                extra = {"dump": {k: v for k, v in meta.items() if k != "header"}}
                with outfiles.atomic_path(out) as tmp:
                    n = logexport.write_npz(sel, tmp, st.header.get("config", {}), extra)
            elif fmt in ("mcap", "mat"):
                assert out is not None
                binary = logexport.write_mcap if fmt == "mcap" else logexport.write_mat
                n = _write_binary(fmt, out, lambda tmp: binary(sel, tmp, meta))
            elif out is not None:
                with outfiles.atomic_path(out) as tmp, open(tmp, "w") as f:
                    n = _text(fmt, sel, f, meta)
            else:
                n = _text(fmt, sel, sys.stdout, meta)
                sys.stdout.flush()
    except MemoryError:
        raise click.ClickException(
            f"not enough memory to export {path} as {fmt} (every format is read "
            "block by block): export a part with --from/--to or --engagement"
        ) from None
    if out is not None:
        click.echo(f"{n} records -> {out}", err=True)


def _text(fmt: str, sel: Any, f: Any, meta: Dict[str, Any]) -> int:
    if fmt == "csv":
        return logexport.write_csv(sel, f, meta)
    return logexport.write_json(sel, f, meta)
