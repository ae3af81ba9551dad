"""The simulated rig's commands (``furuta-rt sim``): push it, place it in a
state, hold joints and release them (a hand on the rig), stall the RT
thread's next read (a stuck driver).  Checked here; carried out by the
simulated rig its backend unit offers (hw/backends.py ``sim_rig``): the C sim
backend (``backend.kind: sim``) or the simulated Sensoray board
(``backend.kind: s626`` with ``backend.s626.library: simulated``), whose state
file the daemon's backend reads through comedi.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from furuta_rt.config.types import Config
from furuta_rt.core import Backend
from furuta_rt.hw import backends
from furuta_rt.runtime.errors import SupervisorError

NOT_SIMULATED = (
    "sim commands need a simulated rig: backend.kind: sim, or backend.kind: s626 "
    "with backend.s626.library: simulated (the simulated board)"
)


def _hold_q(hold: Any) -> list:
    """[q1 or None, q2 or None] from a request's ``hold``."""
    if not isinstance(hold, (list, tuple)) or len(hold) != 2:
        raise SupervisorError("hold must be [q1, q2] in rad (null: that joint is free)")
    out: List[Optional[float]] = []
    for v in hold:
        if v is None:
            out.append(None)
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise SupervisorError("hold must be [q1, q2] of finite numbers in rad, or null")
        out.append(float(v))
    if out == [None, None]:
        raise SupervisorError("hold needs q1 or q2 (release lets go of both)")
    return out


def apply(
    be: Optional[Backend],
    cfg: Optional[Config] = None,
    *,
    disturb: Optional[Sequence[float]] = None,
    for_s: float = 0.1,
    state: Optional[Sequence[float]] = None,
    stall_s: Optional[float] = None,
    hold: Optional[Sequence[Optional[float]]] = None,
    release: bool = False,
) -> Dict[str, Any]:
    """What was done, as {"state": ..., "hold": ..., "release": ...,
    "stall_s": ..., "disturb": ...}; the backend unit of ``cfg`` says which
    simulated rig takes them (``be``: the open backend, None without a daemon)."""
    rig = None if cfg is None else backends.sim_rig(cfg, be)
    if rig is None:
        raise SupervisorError(NOT_SIMULATED)
    try:
        return _apply(rig, disturb, for_s, state, stall_s, hold, release)
    except ValueError as e:  # a verb this rig cannot do, said by its unit
        raise SupervisorError(str(e)) from None
    except OSError as e:  # the board's state file (SimboardError)
        raise SupervisorError(f"the simulated board did not take it: {e}") from None


def _apply(
    rig: backends.SimRig,
    disturb: Optional[Sequence[float]],
    for_s: float,
    state: Optional[Sequence[float]],
    stall_s: Optional[float],
    hold: Optional[Sequence[Optional[float]]],
    release: bool,
) -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    if state is not None:
        x = [float(v) for v in state]
        if len(x) != 4 or not all(np.isfinite(x)):
            raise SupervisorError("state must be 4 finite numbers [q1, q2, dq1, dq2]")
        rig.place(x)
        out["state"] = x
    if release:
        rig.release()
        out["release"] = True
    if hold is not None:
        q = _hold_q(hold)
        rig.hold(q[0], q[1])
        out["hold"] = q
    if stall_s is not None:
        st = float(stall_s)
        if not (0 < st <= 60):
            raise SupervisorError("stall_s must be 0 < stall_s <= 60 s")
        rig.stall(st)
        out["stall_s"] = st
    if disturb is not None:
        d = [float(v) for v in disturb]
        if len(d) != 2 or not all(np.isfinite(d)) or not (0 < for_s <= 10):
            raise SupervisorError(
                "disturb must be [tau_arm, tau_pend] in N·m and 0 < for_s <= 10 s"
            )
        rig.push(d[0], d[1], float(for_s))
        out["disturb"] = d
    return out


def request_error(req: Dict[str, Any]) -> Optional[str]:
    """A ``sim`` request's fields of the wrong type, as the error to send
    back (None if they are usable): never Python's own text ("'int' object
    is not iterable")."""

    def num(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    for key, n, what in (("disturb", 2, "[tau_arm, tau_pend] in N·m"),
                         ("state", 4, "[q1, q2, dq1, dq2] in rad and rad/s")):  # fmt: skip
        v = req.get(key)
        if v is not None and not (isinstance(v, list) and len(v) == n and all(map(num, v))):
            return f'malformed request: "{key}" must be a list of {n} numbers, {what}'
    for key in ("for_s", "stall_s"):
        v = req.get(key)
        if v is not None and not num(v):
            return f'malformed request: "{key}" must be a number of seconds'
    return None
