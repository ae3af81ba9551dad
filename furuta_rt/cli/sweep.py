"""``furuta-rt sweep`` and ``furuta-rt tune``: click commands only (the
work is in :mod:`furuta_rt.study.sweep`, ``sweep_exec``, ``sweep_out`` and
``tune``).  Every problem with the config, the spec or the scheduler is a
usage error (exit 2) before any point runs.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from typing import Any, Dict, List, Optional

import click
import yaml

from furuta_rt import config as cfgmod
from furuta_rt import controllers, outfiles, params
from furuta_rt.cli import common
from furuta_rt.cli.common import config_option, load, set_option
from furuta_rt.config import layers
from furuta_rt.hw import backends
from furuta_rt.study import sweep as sw
from furuta_rt.study import sweep_exec, sweep_out
from furuta_rt.study import tune as tn
from furuta_rt.study.sweep_exec import ExecError, check_workers, connect, default_workers
from furuta_rt.study.sweep_out import OUTPUT_COLS

__all__ = ["sweep", "tune"]

workers_option = click.option(
    "--workers",
    type=click.IntRange(1, 4096),
    default=None,
    help="Local worker processes (default: the CPUs this process may use; 1 runs in this process).",
)
scheduler_option = click.option(
    "--scheduler",
    default=None,
    metavar="tcp://HOST:PORT",
    help="Run on this Dask scheduler instead of a local pool (needs the [cluster] extra).",
)
timeout_option = click.option(
    "--scheduler-timeout",
    type=click.FloatRange(0.1, 3600),
    default=10.0,
    show_default=True,
    metavar="S",
    help="How long to wait for the Dask scheduler to answer (s).",
)
lanes_option = click.option(
    "--lanes",
    type=click.IntRange(1, 8),
    default=None,
    help="Experiments side by side in one C call (default 4; the numbers do not depend on it).",
)


def _client(scheduler: Optional[str], timeout_s: float) -> Any:
    if not scheduler:
        return None
    try:
        client = connect(scheduler, timeout_s)
    except ExecError as e:
        raise click.UsageError(str(e)) from None
    try:
        check_workers(client, timeout_s)
    except ExecError as e:
        client.close()
        raise click.UsageError(str(e)) from None
    return client


def _workers(workers: Optional[int]) -> int:
    return workers if workers is not None else default_workers()


@click.command()
@config_option
@set_option
@click.option(
    "--spec",
    "spec_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="The sweep spec (YAML; see docs/sweeps.md).",
)
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False),
    help="Directory for results.csv, results.parquet, summary.md and figures.",
)
@workers_option
@scheduler_option
@timeout_option
@click.option(
    "--batch-size",
    type=click.IntRange(1, 100000),
    default=None,
    help="Points per task (default: about 4 tasks per worker, at most 64 points).",
)
@lanes_option
@click.option("--no-plots", is_flag=True, help="No figures, even with matplotlib installed.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--force", is_flag=True, help="Write into an --out directory that is not empty.")
def sweep(
    config_path: str,
    sets: List[str],
    spec_path: str,
    out_dir: str,
    workers: Optional[int],
    scheduler: Optional[str],
    scheduler_timeout: float,
    batch_size: Optional[int],
    lanes: Optional[int],
    no_plots: bool,
    quiet: bool,
    force: bool,
) -> None:
    """Run every free-run experiment a spec describes.

    One row per point.

    The points are the spec's grid (axes, zip) crossed with its seeded
    samples (random, perturb of plant.model.*), each a `run --free-run` of
    the base config with those values.  Exit status 1 if any point failed,
    130 if interrupted by Ctrl-C, 143 by SIGTERM (what finished is written)."""
    base = load(config_path, sets)
    try:
        spec = sw.load_spec(spec_path)
        sw.check_base(base, config_path)
    except sw.SpecError as e:
        raise click.UsageError(f"spec error: {e}") from None
    pts = sw.points(spec, base)
    bad = [p for p in pts if p.overrides is None]
    if len(bad) == len(pts):
        raise click.UsageError(
            f"spec error: no point of {spec_path} can run; point 0: {bad[0].error}"
        )
    try:  # before any work: an output that cannot be written loses nothing
        out = outfiles.check_dir(out_dir, force, "--out", create=False)
    except outfiles.OutputError as e:
        raise click.UsageError(str(e)) from None
    client = _client(scheduler, scheduler_timeout)
    n_workers = _workers(workers)
    lanes = lanes or spec.lanes
    engine = (
        f"Dask at {scheduler}"
        if client is not None
        else f"{n_workers} local worker{'s' if n_workers > 1 else ''}"
    )
    click.echo(
        f"furuta-rt sweep: {sw.describe(spec)}"
        + (f", {len(bad)} of them not runnable (rows with their error)" if bad else "")
        + f"; {engine}",
        err=True,
    )
    rows: Dict[int, Dict[str, Any]] = {}
    for p in bad:
        rows[p.index] = {"error": p.error}
    progress = sweep_exec.Progress(len(pts), enabled=not quiet)
    progress.settled(len(bad), len(bad))

    def on_rows(got: List[Any]) -> None:
        progress.update(len(got), sum(1 for _, r in got if r.get("error")))

    t0 = time.monotonic()
    good = [(p.index, p.overrides) for p in pts if p.overrides is not None]
    # The signals set the stop flag from the start of the work to the exit: a
    # Ctrl-C (or another one) while the results are written does not cut the
    # writing short, nor (as the command's own process) one that arrives as
    # the process exits with its status.
    with sweep_exec.stop_on_signals(restore=not common.AS_COMMAND) as stop:
        try:
            done, interrupted = sweep_exec.execute(
                good,
                workers=n_workers,
                client=client,
                size=batch_size,
                lanes=lanes,
                on_rows=on_rows,
                base=sw.sweep_base(spec, base),
                stop=stop,
            )
        finally:
            if client is not None:
                client.close()
        progress.close()
        wall = time.monotonic() - t0
        rows.update(done)
        table = []
        for p in pts:
            if p.index in rows:
                table.append({"point": p.index, **p.inputs, **_blank_outputs(), **rows[p.index]})
        try:
            outfiles.check_dir(out, True, "--out")  # made now; whose it is, again
            files = sweep_out.write_all(
                out,
                spec,
                table,
                config_path,
                len(pts),
                interrupted,
                wall,
                engine,
                plots=not no_plots,
                warn=lambda m: click.echo(f"warning: {m}", err=True),
            )
        except outfiles.OutputError as e:
            raise click.ClickException(str(e)) from None
        except OSError as e:
            raise click.ClickException(
                f"cannot write the results to {out}: {e.strerror or e}; "
                "give --out a directory you may write"
            ) from None
        n_err = sum(1 for r in table if r.get("error"))
        click.echo(
            f"{len(table)} of {len(pts)} points in {wall:.1f} s "
            f"({len(table) / wall if wall > 0 else math.inf:.1f}/s), {n_err} with errors -> "
            f"{files['csv']}"
            + (f", {files['parquet']}" if files["parquet"] else "")
            + f", {files['summary']}",
            err=True,
        )
        if interrupted:
            click.echo(
                f"interrupted ({signal.Signals(stop.signum).name}): the points that finished "
                "are written; the rest did not run",
                err=True,
            )
            sys.exit(128 + stop.signum)
        if n_err:
            sys.exit(1)


def _blank_outputs() -> Dict[str, Any]:
    return {
        c: (float("nan") if c not in ("state", "trip_cause", "error", "ticks") else "")
        for c in OUTPUT_COLS
    }


@click.command()
@config_option
@set_option
@click.option(
    "--budget-rms-tau",
    type=float,
    required=True,
    metavar="N·m",
    help="RMS{tau} over the window may not exceed this (N·m).",
)
@click.option(
    "--keys",
    "keys_text",
    required=True,
    metavar="KEY,KEY,...",
    help="The config values to tune, e.g. controller.fl.kp,controller.fl.delta1,"
    "controller.fl.delta2.",
)
@click.option(
    "--objective",
    default="mav_e",
    show_default=True,
    type=click.Choice(["mav_e", "rms_e", "iae", "ise"]),
    help="The index to minimise.",
)
@click.option(
    "--bounds",
    "bounds_text",
    multiple=True,
    metavar="KEY=LO:HI",
    help="The search box of a key (repeatable; default nominal/5 .. nominal*5).",
)
@click.option("--seed", type=int, default=1, show_default=True, help="Seed of the optimiser.")
@click.option(
    "--maxiter",
    type=click.IntRange(1, 10000),
    default=25,
    show_default=True,
    help="Generations of differential evolution.",
)
@click.option(
    "--popsize",
    type=click.IntRange(2, 1000),
    default=12,
    show_default=True,
    help="Population per key (scipy's popsize).",
)
@workers_option
@scheduler_option
@timeout_option
@lanes_option
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the tuned keys here as a config snippet (nested YAML).",
)
@common.force_option
def tune(
    config_path: str,
    sets: List[str],
    budget_rms_tau: float,
    keys_text: str,
    objective: str,
    bounds_text: List[str],
    seed: int,
    maxiter: int,
    popsize: int,
    workers: Optional[int],
    scheduler: Optional[str],
    scheduler_timeout: float,
    lanes: Optional[int],
    out_path: Optional[str],
    force: bool,
) -> None:
    """Tune gains: minimise an index within a torque budget.

    Finds the values of --keys that minimise --objective with RMS{tau}
    within --budget-rms-tau (free-run experiments of the config).

    For tau_fl the tuning condition Δ2 > κ2 (eq. 66) is a constraint: no
    answer breaks it.  Exit status 1 if no point of the box met the budget."""
    try:
        import scipy  # noqa: F401  (an optional extra: imported only here)
    except ImportError:
        raise click.UsageError("tune needs scipy: pip install 'furuta-rt[cluster]'") from None
    base = load(config_path, sets)
    out_checked = common.output_path(out_path, force, "--out")  # before any work
    if not backends.of(base).batchable:
        batchable = [k.name for k in backends.registry().values() if k.batchable]
        raise click.UsageError(
            f"tune runs the simulated plant: backend.kind must be one of {', '.join(batchable)}"
        )
    if not budget_rms_tau > 0:
        raise click.UsageError(f"--budget-rms-tau {budget_rms_tau}: a torque > 0 N·m")
    keys = [k.strip() for k in keys_text.split(",") if k.strip()]
    try:
        tn.check_keys(keys, base)
        bounds = tn.parse_bounds(bounds_text, keys, base)
    except tn.TuneError as e:
        raise click.UsageError(str(e)) from None
    client = _client(scheduler, scheduler_timeout)
    n_workers = _workers(workers)
    t0 = time.monotonic()

    tty = sys.stderr.isatty()

    def progress(gen: int, best: Any) -> None:
        b = (
            f"best {objective} {best.objective:.6g}, RMS{{tau}} {best.row['rms_tau']:.4g}"
            if best
            else "nothing within the budget yet"
        )
        if tty:
            click.echo(f"\rgeneration {gen}/{maxiter + 1}: {b}        ", nl=False, err=True)
        elif gen % 5 == 0:
            click.echo(f"generation {gen}/{maxiter + 1}: {b}", err=True)

    # Ctrl-C and SIGTERM set the stop flag (see `sweep`); the generation
    # under way is cut short
    with sweep_exec.stop_on_signals(restore=not common.AS_COMMAND) as stop:
        try:
            res = tn.tune(
                base,
                keys,
                budget_rms_tau,
                objective=objective,
                bounds=bounds,
                seed=seed,
                maxiter=maxiter,
                popsize=popsize,
                workers=n_workers,
                client=client,
                lanes=lanes or 4,
                progress=progress,
                stop=stop,
            )
        except KeyboardInterrupt:
            click.echo("\ninterrupted: no answer", err=True)
            sys.exit(128 + (stop.signum or signal.SIGINT))
        finally:
            if client is not None:
                client.close()
    if tty:
        click.echo("", err=True)
    wall = time.monotonic() - t0
    bl = res.baseline
    click.echo(
        f"searched {len(res.trials)} points in {wall:.1f} s, box "
        + ", ".join(f"{k} in [{lo:.4g}, {hi:.4g}]" for k, (lo, hi) in zip(keys, bounds))
    )
    click.echo(
        "config's own values: "
        + ", ".join(f"{k} = {v:g}" for k, v in bl.values.items())
        + (
            f": {objective} = {bl.row.get(objective, math.nan):.6g}, RMS{{tau}} = "
            f"{bl.row.get('rms_tau', math.nan):.4g} N·m"
            if not bl.why or bl.row.get("rms_tau")
            else ""
        )
        + ("" if bl.feasible else f" (not within the constraints: {bl.why})")
    )
    if res.best is None:
        feas = [
            t
            for t in res.trials
            if t.row.get("rms_tau") == t.row.get("rms_tau")
            and "rms_tau" in t.row
            and t.row.get("state") != "TRIPPED"
        ]
        closest = min(feas, key=lambda t: t.row["rms_tau"]) if feas else None
        click.echo(
            f"no point of the box met RMS{{tau}} <= {budget_rms_tau:g} N·m"
            + (
                ": the lowest RMS{tau} found was "
                f"{closest.row['rms_tau']:.4g} N·m at "
                + ", ".join(f"{k} = {v:.4g}" for k, v in closest.values.items())
                + f" ({objective} = {closest.objective:.6g})"
                if closest
                else ""
            )
        )
        sys.exit(1)
    b = res.best
    click.echo(
        "tuned: "
        + ", ".join(f"{k} = {v:g}" for k, v in b.values.items())
        + f": {objective} = {b.objective:.6g}, RMS{{tau}} = {b.row['rms_tau']:.4g} N·m "
        f"(budget {budget_rms_tau:g}), peak |tau| {b.row['peak_tau_nm']:.3g} N·m"
    )
    for note in tn.edge_notes(b.values, keys, bounds):
        click.echo(f"  note: {note}")
    kind = controllers.get(base.controller.kind)
    if kind.note is not None:
        prefix = f"controller.{kind.name}."
        mine = {k: v for k, v in b.values.items() if k.startswith(prefix)}
        sec = cfgmod.controller_section(cfgmod.replace(base, mine, "the tuned values"), kind.name)
        line = kind.note(sec, params.theta(base))
        if line:
            click.echo(f"  {line}")
    bl_obj = bl.row.get(objective, math.nan)
    if not math.isnan(bl_obj):
        verdict = (
            "better than"
            if b.objective < bl_obj
            else "NOT better than: no values in the box meet the budget and beat"
        )
        click.echo(
            f"  {objective} {b.objective:.6g}: {verdict} the config's own values' "
            f"{bl_obj:.6g}"
            + (
                ""
                if bl.feasible
                else f" (at RMS{{tau}} {bl.row.get('rms_tau', math.nan):.4g} N·m, over the budget)"
            )
        )
    if out_path:
        given = "".join(f" --set {s}" for s in sets)
        assert out_checked is not None
        outfiles.write_text(
            out_checked,
            f"# furuta-rt tune {' '.join(f'--config {c}' for c in layers.paths_of(config_path))}{given}\n"
            f"# {objective} = {b.objective:.6g}, RMS{{tau}} = {b.row['rms_tau']:.4g} N·m "
            f"<= {budget_rms_tau:g}\n"
            + yaml.safe_dump(tn.snippet(keys, b.values), sort_keys=False),
        )
        click.echo(f"  -> {out_path}")
