"""Display frames of the scope: the records of one display period, reduced.

numpy only (the server imports aiohttp; this does not).  A frame holds, for
each signal, its last value and its min and max over the frame's records,
so a one-tick spike still shows at a 30 Hz display rate.  Positions are the
measured ones (what the controller sees); e1 = q_d1 - q1_m.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from furuta_rt.core import STATE_NAMES, trip_name

#: (key, label, unit, how it is computed from the records)
SIGNALS: List[Tuple[str, str, str]] = [
    ("q1", "q1 (measured)", "rad"),
    ("qd1", "q_d1", "rad"),
    ("q2", "q2 (measured)", "rad"),
    ("e1", "e1 = q_d1 - q1", "rad"),
    ("tau", "τ applied", "N·m"),
    ("dq1", "dq1 estimate", "rad/s"),
    ("dq2", "dq2 estimate", "rad/s"),
    ("lat", "wake latency", "µs"),
    ("comp", "compute time", "µs"),
]


def signal_values(recs: np.ndarray) -> Dict[str, np.ndarray]:
    """Each signal of SIGNALS over an array of records."""
    return {
        "q1": recs["q1_m"],
        "qd1": recs["qd1"],
        "q2": recs["q2_m"],
        "e1": recs["qd1"] - recs["q1_m"],
        "tau": recs["tau"],
        "dq1": recs["dq1_est"],
        "dq2": recs["dq2_est"],
        "lat": recs["wake_latency_ns"] / 1e3,
        "comp": recs["compute_ns"] / 1e3,
    }


def _num(v: float) -> Optional[float]:
    v = float(v)
    return v if math.isfinite(v) else None  # JSON has no NaN


class FrameBuilder:
    """Turns the records observed since the last frame into one frame."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.lost = 0  # records the ring overwrote before this observer read them
        self.seq = 0

    def frame(self, recs: np.ndarray, lost: int = 0) -> Optional[Dict[str, Any]]:
        self.lost += lost
        if not len(recs):
            return None
        vals = signal_values(recs)
        last = recs[-1]
        self.seq += 1
        out: Dict[str, Any] = {
            "type": "frame",
            "seq": self.seq,
            "tick0": int(recs["tick"][0]),
            "tick": int(last["tick"]),
            "t_run": float(last["tick"]) * self.period_s,  # s since the loop started
            "t": float(last["t"]),  # trajectory time (0 until engaged, restarts each engagement)
            "n": int(len(recs)),
            "state": STATE_NAMES.get(int(last["state"]), str(int(last["state"]))),
            "trip_cause": trip_name(int(last["trip_cause"])),
            "overruns": int(last["overruns"]),
            "flags": int(np.bitwise_or.reduce(recs["flags"])),
            "lost": self.lost,
        }
        for k, v in vals.items():
            with np.errstate(invalid="ignore"):
                out[k] = [
                    _num(v[-1]),
                    _num(np.nanmin(v)) if np.isfinite(v).any() else None,
                    _num(np.nanmax(v)) if np.isfinite(v).any() else None,
                ]
        return out
