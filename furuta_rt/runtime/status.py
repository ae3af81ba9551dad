"""What the supervisor reports (`furuta-rt status`, `status --json`): the
states in the one vocabulary, the loop's counters and timing, the log's
health, what is not known (a stalled loop, an output that could not be
zeroed), the swing-up's mode, and the last record."""

from __future__ import annotations

import time
from typing import Any, Dict, Optional

import numpy as np

from furuta_rt import params
from furuta_rt.core import lib
from furuta_rt.runtime import dirs, timing


def of(sup: Any) -> Dict[str, Any]:
    """The status of a :class:`furuta_rt.runtime.supervisor.Supervisor`
    (typed Any: the supervisor imports this module), as `furuta-rt status`
    and the scope show it."""
    assert sup.loop is not None and sup.ring is not None
    st = sup.loop.stats()
    last = sup.last
    out: Dict[str, Any] = {
        "state": sup.state.value,
        "loop_state": sup.loop.state,
        "trip_cause": sup.trip_cause,
        "controller": sup.cfg.controller.kind,
        "ticks": st["ticks"],
        "overruns": st["overruns"],
        "ring_drops": sup.ring.drops,
        "ring": dirs.ring_name(sup.cfg),
        "action_slot": sup.action.name if getattr(sup, "action", None) else None,
        "log": str(sup.log_path) if sup.log_path else None,
        "log_pending_blocks": sup.log.pending if sup.log else 0,
        "log_dropped_blocks": (sup.log.dropped_blocks + sup.log.failed_blocks if sup.log else 0),
        "log_refused_blocks": sup.log.failed_blocks if sup.log else 0,
        "log_incomplete": bool(sup.log and (sup.log.dropped_blocks or sup.log.failed_blocks)),
        "log_error": sup.log.error if sup.log else None,
        "loop_stalled": sup.stalled,
        "stalled_s": (round(time.monotonic() - sup._ticks_at, 3) if sup.stalled else 0.0),
        "output_unknown": sup.output_unknown or sup.loop.output_unknown,
        "wake_latency_us_max": st["wake_latency_ns"]["max"] / 1e3,
        "compute_us_max": st["compute_ns"]["max"] / 1e3,
        "timing": timing.from_stats(st),  # the loop's histograms (the scope draws them)
        "rt": sup.loop.rt_info,
        "mode": _mode(last),
        # what the tick says, not what was asked: a catch request waiting now
        "waiting_for": "catch" if st["catch"]["waiting"] else None,
        "catch": {
            "in_window_ticks": st["catch"]["count"],
            "hold_ticks": params.catch_hold_ticks(sup.cfg),
            "timeouts": st["catch"]["timeouts"],
        },
        "catches": sup.catches,
        "falls": sup.falls,
    }
    if last is not None:
        out.update(
            {k: float(last[k]) for k in ("t", "q1_m", "q2_m", "dq1_est", "dq2_est", "qd1", "tau")}
        )
    return out


def _mode(last: Optional[np.void]) -> str:
    """What the loop ran in its last tick: control, swing_up, let_down or idle."""
    if last is None or int(last["state"]) != lib.FR_STATE_ENGAGED:
        return "idle"
    f = int(last["flags"])
    if f & lib.FR_RECF_SWINGUP:
        return "swing_up"
    if f & lib.FR_RECF_LETDOWN:
        return "let_down"
    return "control"
