"""A swing-up run in the C batch (csrc/batch.c, a sweep's point): the
swing-up columns of its table row (the names of ``run --summary-json``'s
``swing_up``, flattened with the ``swingup.`` prefix (not ``swing_up.``: that is
the config section, and ``swing_up.tau_max_nm`` is also an input), and the push's fall
and re-catch), and the catch statistics of a sweep's summary.  The batch
drives a swing-up run as :func:`furuta_rt.engine.swingup.free_run` does,
chunk for chunk; the push after the first catch (``plant.push``) enters its
``fr_batch_exp`` in :func:`furuta_rt.params.batch_exp`."""

from __future__ import annotations

import math
from typing import Any, Dict, Iterable, List, Sequence

import numpy as np

Row = Dict[str, Any]

#: the swing-up columns of a sweep's row
COLUMNS = (
    "swingup.caught",
    "swingup.time_to_catch_s",
    "swingup.q1_max_rad",
    "swingup.tau_max_nm",
    "swingup.falls",
    "swingup.catches",
    "swingup.let_down_rested",
    "swingup.push_fell_t_s",
    "swingup.recatch_s",
)


def row(r: Any) -> Dict[str, Any]:
    """The swing-up columns of one ``fr_batch_result`` (NaN / empty for a
    run that did not start with the swing-up)."""
    if not r.su_run:
        return {k: math.nan for k in COLUMNS}
    return {
        "swingup.caught": bool(r.caught),
        "swingup.time_to_catch_s": r.time_to_catch_s,
        "swingup.q1_max_rad": r.su_q1_max_rad,
        "swingup.tau_max_nm": r.su_tau_max_nm,
        "swingup.falls": int(r.falls),
        "swingup.catches": int(r.catches),
        "swingup.let_down_rested": bool(r.let_down_rested),
        "swingup.push_fell_t_s": r.push_fell_t_s,
        "swingup.recatch_s": r.recatch_s,
    }


# ---- the catch statistics of a sweep (summary.md) -------------------------------

#: what a catch must meet to count in the summary: within this time, s ...
CATCH_WITHIN_S = 10.0
#: ... with the arm within this, rad; a push's re-catch within RECATCH_WITHIN_S
Q1_WITHIN_RAD = math.pi
RECATCH_WITHIN_S = 5.0


def has_swing_up(rows: Sequence[Row]) -> bool:
    return any(r.get("swingup.caught") in (True, False) for r in rows)


def _fin(vals: Iterable[Any]) -> List[float]:
    return [float(v) for v in vals if isinstance(v, (int, float)) and math.isfinite(v)]


def stats(rows: Sequence[Row]) -> Dict[str, Any]:
    """Catch rate, time to catch, |q1| and |tau| while swinging, and the
    push's re-catch over the swing-up rows that ran."""
    su = [r for r in rows if not r.get("error") and r.get("swingup.caught") in (True, False)]
    good = [
        r
        for r in su
        if r["swingup.caught"]
        and r["swingup.time_to_catch_s"] <= CATCH_WITHIN_S
        and r["swingup.q1_max_rad"] <= Q1_WITHIN_RAD
    ]
    fell = [r for r in su if _fin([r.get("swingup.push_fell_t_s")])]
    re = [r for r in fell if _fin([r.get("swingup.recatch_s")])]
    re_ok = [r for r in re if r["swingup.recatch_s"] <= RECATCH_WITHIN_S]
    t = _fin(r["swingup.time_to_catch_s"] for r in su)
    return {
        "runs": len(su),
        "caught": sum(1 for r in su if r["swingup.caught"]),
        "good": len(good),
        "t": t,
        "q1": _fin(r["swingup.q1_max_rad"] for r in su),
        "tau": _fin(r["swingup.tau_max_nm"] for r in su),
        "fell": len(fell),
        "recaught": len(re),
        "recaught_ok": len(re_ok),
        "rt": _fin(r["swingup.recatch_s"] for r in re),
    }


def _pct(n: int, d: int) -> str:
    return f"{n}/{d} ({100.0 * n / d:.2f} %)" if d else "0/0"


def _q(v: List[float], q: float) -> str:
    return f"{float(np.quantile(v, q)):.3g}" if v else "-"


def stats_line(label: str, s: Dict[str, Any]) -> str:
    return (
        f"| {label} | {s['runs']} | {_pct(s['good'], s['runs'])} | {_pct(s['caught'], s['runs'])} "
        f"| {_q(s['t'], 0.5)} / {_q(s['t'], 0.99)} / {_q(s['t'], 1.0)} "
        f"| {_q(s['q1'], 1.0)} | {_q(s['tau'], 1.0)} "
        f"| {_pct(s['recaught_ok'], s['fell'])} | {_q(s['rt'], 0.5)} / {_q(s['rt'], 1.0)} |"
    )


def summary_lines(rows: Sequence[Row], inputs: Sequence[str], max_values: int = 8) -> List[str]:
    """The swing-up section of a sweep's summary.md: over all swing-up rows,
    then per value of each input column with at most max_values values."""
    if not has_swing_up(rows):
        return []
    lines = [
        "Swing-up (caught: within "
        f"{CATCH_WITHIN_S:g} s with |q1| <= {Q1_WITHIN_RAD:.4g} rad while swinging; re-caught: "
        f"a push's fall caught again within {RECATCH_WITHIN_S:g} s):",
        "",
        "| points | runs | caught | caught at all | time to catch median / p99 / max, s "
        "| max \\|q1\\|, rad | max \\|tau\\|, N·m | pushes past the fall-back re-caught "
        "| re-catch median / max, s |",
        "|---|---|---|---|---|---|---|---|---|",
        stats_line("all", stats(rows)),
    ]
    for k in inputs:
        vals = sorted({str(r.get(k)) for r in rows})
        if 1 < len(vals) <= max_values:
            for v in vals:
                lines.append(
                    stats_line(f"{k} = {v}", stats([r for r in rows if str(r.get(k)) == v]))
                )
    return lines + [""]
