"""A swing-up run in the C batch (csrc/batch.c, a sweep's point): the push
after the first catch (``plant.push``) into its ``fr_batch_exp``, and the
swing-up columns of its table row (the names of ``run --summary-json``'s
``swing_up``, flattened with the ``swing_up.`` prefix, and the push's fall
and re-catch).  The batch drives a swing-up run as
:func:`furuta_rt.study.swingup.free_run` does, chunk for chunk."""

from __future__ import annotations

import math
from typing import Any, Dict, Tuple

Config = Dict[str, Any]

#: the swing-up columns of a sweep's row
COLUMNS = (
    "swing_up.caught",
    "swing_up.time_to_catch_s",
    "swing_up.q1_max_rad",
    "swing_up.tau_max_nm",
    "swing_up.falls",
    "swing_up.catches",
    "swing_up.let_down_rested",
    "swing_up.push_fell_t_s",
    "swing_up.recatch_s",
)


def push_ticks(cfg: Config) -> Tuple[int, int, float]:
    """(start after the first catch, length, torque) of the push in ticks;
    length 0: none (also outside a swing-up run, whose clock has no catch)."""
    p = cfg["plant"]["push"]
    period = cfg["loop"]["period_s"]
    n = int(round(p["duration_s"] / period))
    if cfg["arming"]["mode"] != "swing_up" or n == 0 or p["tau_nm"] == 0.0:
        return 0, 0, 0.0
    return int(round(p["after_catch_s"] / period)), n, float(p["tau_nm"])


def set_push(e: Any, cfg: Config) -> None:
    e.push_tick, e.push_ticks, e.push_tau_nm = push_ticks(cfg)


def row(r: Any) -> Dict[str, Any]:
    """The swing-up columns of one ``fr_batch_result`` (NaN / empty for a
    run that did not start with the swing-up)."""
    if not r.su_run:
        return {k: math.nan for k in COLUMNS}
    return {
        "swing_up.caught": bool(r.caught),
        "swing_up.time_to_catch_s": r.time_to_catch_s,
        "swing_up.q1_max_rad": r.su_q1_max_rad,
        "swing_up.tau_max_nm": r.su_tau_max_nm,
        "swing_up.falls": int(r.falls),
        "swing_up.catches": int(r.catches),
        "swing_up.let_down_rested": bool(r.let_down_rested),
        "swing_up.push_fell_t_s": r.push_fell_t_s,
        "swing_up.recatch_s": r.recatch_s,
    }
