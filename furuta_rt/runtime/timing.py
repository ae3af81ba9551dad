"""The loop's timing, as histograms one can see: wake latency, tick compute
time and, where the backend does real I/O, the I/O round trip (its read plus
its write in the tick; the serial link's own round trip, command sent to its
answer received).

The C tick counts every value into log-spaced buckets in the loop's
statistics (csrc/timing.c: 4 buckets per octave from 1.024 µs, each at most
25 % wide, bucket 0 holding everything below; the last one everything
above 68 s) and keeps the worst ticks with their tick index.  Nothing here
runs on the tick path: this module only turns the counts into the summary's
``timing`` section, ``{edges, counts, p50, p99, max}`` per quantity in µs.

The percentiles of a histogram are upper bounds: the upper edge of the
bucket that holds the quantile (at most 25 % above the true value), never
more than the exact maximum.  The maximum is exact.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from furuta_rt.core import lib

N_BUCKETS = int(lib.FR_LOGH_BUCKETS)
#: the bucket edges, ns: bucket i holds [EDGES_NS[i], EDGES_NS[i + 1])
EDGES_NS = np.array([lib.fr_logh_edge_ns(i) for i in range(N_BUCKETS + 1)], dtype=np.int64)

#: summary key -> (stats histogram, worst ticks) of fr_stats
QUANTITIES = {
    "wake_latency_us": ("lat_log", "worst_lat"),
    "compute_us": ("comp_log", "worst_comp"),
    "io_round_trip_us": ("io_log", "worst_io"),
}


def quantile_us(counts: np.ndarray, q: float, max_us: float) -> float:
    """The upper edge (µs) of the bucket holding the q-quantile, at most max_us."""
    n = int(counts.sum())
    if n == 0:
        return 0.0
    k = int(np.searchsorted(np.cumsum(counts), np.ceil(q * n)))
    return float(min(EDGES_NS[min(k + 1, N_BUCKETS)] / 1e3, max_us))


def summarize(counts: Any, max_ns: float, worst: Sequence[Tuple[int, int]] = ()) -> Dict[str, Any]:
    """One quantity's ``{edges, counts, p50, p99, max, worst}``: the buckets
    up to the last non-empty one (edges in µs, one more than counts), worst
    as ``[[tick, µs], ...]`` largest first."""
    c = np.asarray(counts, dtype=np.int64)
    nz = np.nonzero(c)[0]
    last = int(nz[-1]) + 1 if len(nz) else 0
    mx = float(max_ns) / 1e3 if len(nz) else 0.0
    return {
        "edges": [float(e) / 1e3 for e in EDGES_NS[: last + 1]] if last else [],
        "counts": [int(x) for x in c[:last]],
        "p50": quantile_us(c, 0.50, mx),
        "p99": quantile_us(c, 0.99, mx),
        "max": mx,
        "worst": [[int(t), float(ns) / 1e3] for t, ns in worst],
    }


def from_stats(st: Dict[str, Any]) -> Dict[str, Any]:
    """The ``timing`` section from :meth:`furuta_rt.core.Loop.stats`; the I/O
    round trip only where the backend's I/O was timed."""
    maxes = {
        "wake_latency_us": st["wake_latency_ns"]["max"],
        "compute_us": st["compute_ns"]["max"],
        "io_round_trip_us": st.get("io_max_ns", 0),
    }
    out: Dict[str, Any] = {}
    for key, (hist, worst) in QUANTITIES.items():
        if key == "io_round_trip_us" and not st.get("io_count"):
            continue
        out[key] = summarize(st["log_hist"][hist], maxes[key], st["worst"][worst])
    return out


def bucket_of(ns: np.ndarray) -> np.ndarray:
    """The bucket of each value (as the C tick counts it), in numpy."""
    v = np.maximum(np.asarray(ns, dtype=np.int64), 0)
    return np.minimum(np.searchsorted(EDGES_NS, v, side="right") - 1, N_BUCKETS - 1)


def from_records(recs: np.ndarray, n_worst: int = int(lib.FR_WORST_TICKS)) -> Dict[str, Any]:
    """The same section from a run's records (a log written before the
    histograms were, or a part of a run): wake latency and compute time; the
    I/O round trip only where the records hold it (the serial link's own
    round trip, ``io_ns`` > 0 on its answered ticks; other backends' I/O
    time is not in the records)."""
    out: Dict[str, Any] = {}
    cols: List[Tuple[str, str, Optional[np.ndarray]]] = [
        ("wake_latency_us", "wake_latency_ns", None),
        ("compute_us", "compute_ns", None),
    ]
    if "io_ns" in (recs.dtype.names or ()) and len(recs) and bool((recs["io_ns"] > 0).any()):
        cols.append(("io_round_trip_us", "io_ns", recs["io_ns"] > 0))
    for key, col, keep in cols:
        sel = recs if keep is None else recs[keep]
        v = sel[col].astype(np.int64) if len(sel) else np.zeros(0, np.int64)
        counts = np.bincount(bucket_of(v), minlength=N_BUCKETS)[:N_BUCKETS]
        order = np.argsort(-v, kind="stable")[:n_worst]
        worst = [(int(sel["tick"][i]), int(v[i])) for i in order]
        out[key] = summarize(counts, float(v.max()) if len(v) else 0.0, worst)
    return out


def of_run(events: List[Dict[str, Any]], recs: np.ndarray) -> Tuple[Dict[str, Any], str]:
    """A run log's timing and where it came from: the histograms the loop
    counted (its stop event), else those of its records."""
    for e in reversed(events):
        if e.get("event") == "stop" and isinstance(e.get("timing"), dict):
            return e["timing"], "loop"
    return from_records(recs), "records"


def format_table(timing: Dict[str, Any]) -> str:
    """The histograms as text: one block per quantity, a bar per bucket."""
    lines: List[str] = []
    for key, h in timing.items():
        if not isinstance(h, dict) or "counts" not in h:
            continue
        n = sum(h["counts"])
        lines.append(
            f"{key[:-3]} (µs): {n} ticks, p50 <= {h['p50']:.2f}, p99 <= {h['p99']:.2f}, "
            f"max {h['max']:.2f}"
        )
        peak = max(h["counts"] or [1]) or 1
        for lo, hi, c in zip(h["edges"], h["edges"][1:], h["counts"]):
            if c:
                bar = "#" * max(1, round(40 * c / peak))
                lines.append(f"  [{lo:9.2f}, {hi:9.2f})  {c:9d}  {bar}")
        if h.get("worst"):
            lines.append(
                "  worst ticks: " + ", ".join(f"{t} ({us:.1f})" for t, us in h["worst"][:8])
            )
    return "\n".join(lines)


def plot(timing: Dict[str, Any], out: str, title: Optional[str] = None) -> None:
    """One PNG: a log-x step histogram per quantity."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in QUANTITIES if k in timing and timing[k].get("counts")]
    fig, axes = plt.subplots(len(keys) or 1, 1, figsize=(7, 2.4 * max(1, len(keys))))
    axes = np.atleast_1d(axes)
    for ax, key in zip(axes, keys):
        h = timing[key]
        ax.stairs(h["counts"], h["edges"], fill=True, alpha=0.6)
        ax.set_xscale("log")
        ax.set_yscale("log")
        for q in ("p50", "p99", "max"):
            ax.axvline(max(h[q], 1e-3), ls=":", color="k", lw=0.8)
            ax.text(max(h[q], 1e-3), ax.get_ylim()[1], q, fontsize=7, va="top")
        ax.set_xlabel(f"{key[:-3].replace('_', ' ')} (µs)")
        ax.set_ylabel("ticks")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
