"""A sweep's outputs: results.csv (and results.parquet with pyarrow),
summary.md, and with matplotlib the figures (an index over a 2-D grid as
a heat map; the distribution of MAV{e} and the trip rate over samples)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence

import numpy as np

from furuta_rt import outfiles
from furuta_rt.study import swingup_batch
from furuta_rt.study.sweep import Spec, describe, input_columns, summary_keys

Row = Dict[str, Any]

OUTPUT_COLS = list(summary_keys()) + [
    "peak_tau_nm",
    "peak_tau_window_nm",
    "state",
    "trip_cause",
    "trip_t_s",
    "ticks",
    "error",
]


def columns(spec: Spec) -> List[str]:
    return ["point"] + input_columns(spec) + OUTPUT_COLS


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)  # round-trips exactly; nan as "nan"
    return str(v)


def write_csv(path: Path, rows: Sequence[Row], cols: Sequence[str]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])


def read_csv(path: Path) -> List[Dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def write_parquet(path: Path, rows: Sequence[Row], cols: Sequence[str]) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    data = {c: [r.get(c) for r in rows] for c in cols}
    arrays = {}
    for c, vals in data.items():
        try:
            arrays[c] = pa.array(vals)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[c] = pa.array([None if v is None else str(v) for v in vals])
    pq.write_table(pa.table(arrays), path)
    return True


def _finite(rows: Sequence[Row], key: str) -> List[float]:
    out = []
    for r in rows:
        v = r.get(key)
        if isinstance(v, (int, float)) and math.isfinite(v):
            out.append(float(v))
    return out


def _q(vals: List[float], q: float) -> float:
    return float(np.quantile(vals, q)) if vals else float("nan")


def write_summary(
    path: Path,
    spec: Spec,
    rows: Sequence[Row],
    config_path: str,
    total: int,
    interrupted: bool,
    figures: Sequence[str],
    wall_s: float,
    engine: str,
) -> None:
    ran = [r for r in rows if not r.get("error")]
    errors = [r for r in rows if r.get("error")]
    tripped = [r for r in ran if r.get("state") == "TRIPPED"]
    lines = [
        f"# Sweep of {config_path}",
        "",
        f"{describe(spec)}; {len(rows)} of {total} done"
        + (" (interrupted: the rest did not run)" if interrupted else "")
        + f", {len(errors)} with errors, {len(tripped)} tripped"
        + (f" ({100.0 * len(tripped) / len(ran):.1f} % of those that ran)" if ran else "")
        + f"; {engine}, {wall_s:.1f} s.",
        "",
    ]
    kept = [r for r in ran if r.get("state") != "TRIPPED"]
    if kept:
        lines += [
            f"Over the {len(kept)} points that ran without a trip:",
            "",
            "| index | min | p5 | median | p95 | max |",
            "|---|---|---|---|---|---|",
        ]
        for k in ("mav_e", "rms_e", "rms_tau", "iae", "ise", "peak_tau_nm"):
            v = _finite(kept, k)
            if v:
                lines.append(
                    f"| {k} | {min(v):.6g} | {_q(v, 0.05):.6g} | {_q(v, 0.5):.6g} | "
                    f"{_q(v, 0.95):.6g} | {max(v):.6g} |"
                )
        lines.append("")
        ok = [r for r in ran if r.get("state") != "TRIPPED" and _finite([r], "mav_e")]
        if ok:
            best = min(ok, key=lambda r: r["mav_e"])
            ins = ", ".join(f"{k} = {best[k]!r}" for k in input_columns(spec) if k in best)
            lines += [
                f"Lowest MAV{{e}} without a trip: point {best['point']} "
                f"({ins or 'the base config'}): MAV{{e}} = {best['mav_e']:.6g} rad, "
                f"RMS{{tau}} = {best['rms_tau']:.6g} N·m.",
                "",
            ]
    lines += swingup_batch.summary_lines(ran, input_columns(spec))
    if tripped:
        causes: Dict[str, int] = {}
        for r in tripped:
            causes[r["trip_cause"]] = causes.get(r["trip_cause"], 0) + 1
        lines += ["Trip causes: " + ", ".join(f"{c} {n}" for c, n in sorted(causes.items())), ""]
    if errors:
        lines += ["Errors (first 10):", ""]
        lines += [f"- point {r['point']}: {r['error']}" for r in errors[:10]]
        lines.append("")
    if figures:
        lines += ["Figures: " + ", ".join(f"[{f}]({f})" for f in figures), ""]
    lines += [
        "Columns of results.csv: `point`, the inputs, then the indexes under the names of "
        "`furuta-rt run --summary-json` (fits as `iae_fit.m` ...), `peak_tau_nm` (max |tau| "
        "over the run), `peak_tau_window_nm`, `state`, `trip_cause`, `trip_t_s`, `ticks`, "
        "`error`.",
        "",
    ]
    path.write_text("\n".join(lines))


def _label(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ", ".join(_label(x) for x in v) + "]"
    return str(v)


#: the unit of each index a sweep table has (the names of `run --summary-json`)
INDEX_UNITS = {
    "mav_e": "rad",
    "rms_e": "rad",
    "rms_tau": "N·m",
    "iae": "rad·s",
    "ise": "rad²·s",
    "iae_fit.m": "rad",
    "iae_fit.b": "rad·s",
    "ise_fit.m": "rad²",
    "ise_fit.b": "rad²·s",
    "peak_tau_nm": "N·m",
    "peak_tau_window_nm": "N·m",
    "trip_t_s": "s",
}


def colorbar_label(index: str, samples: bool) -> str:
    """A heatmap's colour-bar label: the index and its unit."""
    unit = INDEX_UNITS.get(index)
    return index + (f" [{unit}]" if unit else "") + (" (mean over samples)" if samples else "")


def figures(out: Path, spec: Spec, rows: Sequence[Row], index: str = "mav_e") -> List[str]:
    """The figures that fit the spec, written as PNG; [] without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    made: List[str] = []
    grid = [(keys, vals) for keys, vals in spec.axes if len(keys) == 1]
    if len(spec.axes) == 2 and len(grid) == 2:
        (kx,), xs = grid[1][0], [v[0] for v in grid[1][1]]
        (ky,), ys = grid[0][0], [v[0] for v in grid[0][1]]
        z = np.full((len(ys), len(xs)), np.nan)
        trip = np.zeros((len(ys), len(xs)))
        count = np.zeros((len(ys), len(xs)))
        errs = np.zeros((len(ys), len(xs)))
        for r in rows:
            if kx not in r or ky not in r or r[kx] not in xs or r[ky] not in ys:
                continue
            i, j = ys.index(r[ky]), xs.index(r[kx])
            if r.get("error"):
                errs[i, j] += 1
                continue
            count[i, j] += 1
            trip[i, j] += r.get("state") == "TRIPPED"
            v = r.get(index)
            if isinstance(v, float) and math.isfinite(v) and r.get("state") != "TRIPPED":
                z[i, j] = v if np.isnan(z[i, j]) else z[i, j] + v
        with np.errstate(invalid="ignore", divide="ignore"):
            ok = count - trip
            z = np.where(ok > 0, z / np.maximum(ok, 1), np.nan)
        fig, ax = plt.subplots(figsize=(6, 4.5))
        im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)), [_label(x) for x in xs])
        ax.set_yticks(range(len(ys)), [_label(y) for y in ys])
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        for i in range(len(ys)):
            for j in range(len(xs)):
                txt = (
                    "trip"
                    if count[i, j] and trip[i, j] == count[i, j]
                    else (
                        f"{z[i, j]:.3g}" if np.isfinite(z[i, j]) else "error" if errs[i, j] else ""
                    )
                )
                ax.text(
                    j,
                    i,
                    txt,
                    ha="center",
                    va="center",
                    color="k",
                    fontsize=8,
                    bbox={"facecolor": "w", "alpha": 0.6, "lw": 0},
                )
        fig.colorbar(im, ax=ax, label=colorbar_label(index, bool(spec.samples)))
        ax.set_title(f"{index} over {ky} x {kx}")
        fig.tight_layout()
        name = f"heatmap_{index}.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        made.append(name)
    if spec.samples > 1:
        ran = [r for r in rows if not r.get("error")]
        keys = spec.grid_keys
        groups: Dict[tuple, List[Row]] = {}
        for r in ran:
            groups.setdefault(tuple(r.get(k) for k in keys), []).append(r)
        if len(groups) > 8:  # too many to tell apart: one distribution
            groups = {(): ran}
        fig, ax = plt.subplots(figsize=(6.5, 4))
        allv = [
            r["mav_e"]
            for r in ran
            if isinstance(r.get("mav_e"), float)
            and math.isfinite(r["mav_e"])
            and r.get("state") != "TRIPPED"
        ]
        bins: Any = (
            list(np.histogram_bin_edges(allv, bins=min(50, max(5, len(allv) // 5)))) if allv else 10
        )
        for g, rs in groups.items():
            vals = [
                r["mav_e"]
                for r in rs
                if r.get("state") != "TRIPPED"
                and isinstance(r.get("mav_e"), float)
                and math.isfinite(r["mav_e"])
            ]
            n_trip = sum(r.get("state") == "TRIPPED" for r in rs)
            label = ", ".join(f"{k.split('.')[-1]} = {_label(v)}" for k, v in zip(keys, g))
            label = (label + ": " if label else "") + f"trip rate {100.0 * n_trip / len(rs):.1f} %"
            if vals:
                ax.hist(
                    vals,
                    bins=bins,
                    histtype="stepfilled" if len(groups) == 1 else "step",
                    lw=1.5,
                    label=label,
                )
            else:
                ax.plot([], [], label=label)
        ax.legend(fontsize=8)
        ax.set_xlabel("MAV{e} (rad)")
        ax.set_ylabel("points that did not trip")
        n_trip = sum(r.get("state") == "TRIPPED" for r in ran)
        rate = 100.0 * n_trip / len(ran) if ran else float("nan")
        what = "model error" if spec.perturb else "random draws"
        ax.set_title(f"MAV{{e}} under {what}: {len(ran)} runs, trip rate {rate:.1f} %")
        fig.tight_layout()
        fig.savefig(out / "mav_e_distribution.png", dpi=110)
        plt.close(fig)
        made.append("mav_e_distribution.png")
    return made


def write_all(
    out: Path,
    spec: Spec,
    rows: Sequence[Row],
    config_path: str,
    total: int,
    interrupted: bool,
    wall_s: float,
    engine: str,
    plots: bool = True,
    warn: Optional[Callable[[str], None]] = None,
) -> Dict[str, Optional[Path]]:
    """Every output into out; a figure that cannot be made is passed to warn
    (the command prints it), never an error."""
    out.mkdir(parents=True, exist_ok=True)
    cols = columns(spec)
    if swingup_batch.has_swing_up(rows):
        cols = cols[:-1] + list(swingup_batch.COLUMNS) + cols[-1:]
    # written in a private directory, then renamed in: a link planted at a
    # name in out is replaced, never followed (furuta_rt/outfiles.py)
    with outfiles.staging_dir(out) as tmp:
        write_csv(tmp / "results.csv", rows, cols)
        has_pq = write_parquet(tmp / "results.parquet", rows, cols)
        try:
            figs = figures(tmp, spec, rows) if plots else []
        except Exception as e:  # a figure never costs the table
            if warn:
                warn(f"no figures ({e.__class__.__name__}: {e})")
            figs = []
        write_summary(
            tmp / "summary.md", spec, rows, config_path, total, interrupted, figs, wall_s, engine
        )
        outfiles.replace_all(tmp, out)
    pq = out / "results.parquet"
    return {
        "csv": out / "results.csv",
        "parquet": pq if has_pq else None,
        "summary": out / "summary.md",
    }
