"""Independent numpy reference of the hand-lifted catch (arming.mode catch;
docs/safety.md, "Arming"): which tick a catch request engages on, or gives
up on, for a sequence of measured positions.

Written from the rule as the docs state it, with numpy run lengths rather
than a per-tick counter, and nothing from furuta_rt: a request taken at tick
r looks at ticks r, r+1, ...; a tick is inside the window when its reading is
fresh and |q2| (|q2 - pi| for a hanging controller, wrapped into (-pi, pi])
<= catch_q2_rad and both speed estimates <= catch_speed_rad_s; the first tick
that ends a run of hold_ticks inside ticks engages; with timeout_ticks > 0 a
request that has looked at that many ticks without engaging gives up in the
last of them.  The speed estimates come from npref's estimators of eq. (60).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from oracle import npref


def wrap(q: np.ndarray) -> np.ndarray:
    """q in (-pi, pi] (elementwise)."""
    r = np.remainder(q + math.pi, 2.0 * math.pi) - math.pi  # [-pi, pi)
    return np.where(r == -math.pi, math.pi, r)


def speeds(q_m: np.ndarray, T: float, cutoff_hz: Optional[float]) -> np.ndarray:
    """The loop's speed estimates of the measured positions q_m (N x 2): the
    backward difference, or it low-pass filtered (cutoff_hz not None)."""
    est = npref.DiffRef(T) if cutoff_hz is None else npref.FilteredDiffRef(T, cutoff_hz)
    return np.array([est.step(q) for q in q_m])


def inside(
    q2: np.ndarray, dq: np.ndarray, q2_rad: float, speed_rad_s: float, hanging: bool = False
) -> np.ndarray:
    off = wrap(q2 - math.pi) if hanging else wrap(q2)
    return (
        (np.abs(off) <= q2_rad)
        & (np.abs(dq[:, 0]) <= speed_rad_s)
        & (np.abs(dq[:, 1]) <= speed_rad_s)
    )


def run_lengths(ok: np.ndarray) -> np.ndarray:
    """For each index, how many trues in a row end there (0 at a false)."""
    ok = np.asarray(ok, dtype=bool)
    idx = np.arange(len(ok))
    last_false = np.maximum.accumulate(np.where(~ok, idx, -1))
    return np.where(ok, idx - last_false, 0)


@dataclass
class Outcome:
    tick: int  #: where the request engaged or gave up (-1: still waiting at the end)
    engaged: bool
    counts: np.ndarray  #: the count after each tick from the request on


def predict(ok: np.ndarray, request_tick: int, hold_ticks: int, timeout_ticks: int = 0) -> Outcome:
    """What a request taken at request_tick does over the ticks ok (inside the
    window or not, one per tick from tick 0)."""
    runs = run_lengths(ok[request_tick:])
    held = np.nonzero(runs >= max(1, hold_ticks))[0]
    first_held = int(held[0]) if len(held) else None
    gave_up = timeout_ticks - 1 if timeout_ticks > 0 and timeout_ticks <= len(runs) else None
    if first_held is not None and (gave_up is None or first_held <= gave_up):
        end, engaged = first_held, True
    elif gave_up is not None:
        end, engaged = gave_up, False
    else:
        return Outcome(-1, False, runs)
    counts = runs[: end + 1].copy()
    counts[end] = 0  # the wait is over: nothing counts any more
    return Outcome(request_tick + end, engaged, counts)
