"""The simulated rig's commands (``furuta-rt sim``): push it, place it in a
state, stall the RT thread's next read (a stuck driver).  Checked here; the
C sim backend carries them out.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

import numpy as np

from furuta_rt.core import Backend
from furuta_rt.hw.sim import SimBackend
from furuta_rt.runtime.errors import SupervisorError


def apply(
    be: Backend,
    *,
    disturb: Optional[Sequence[float]] = None,
    for_s: float = 0.1,
    state: Optional[Sequence[float]] = None,
    stall_s: Optional[float] = None,
) -> Dict[str, Any]:
    """What was done, as {"state": ..., "stall_s": ..., "disturb": ...}."""
    if not isinstance(be, SimBackend):
        raise SupervisorError("sim commands need backend.kind: sim")
    out: Dict[str, Any] = {}
    if state is not None:
        x = [float(v) for v in state]
        if len(x) != 4 or not all(np.isfinite(x)):
            raise SupervisorError("state must be 4 finite numbers [q1, q2, dq1, dq2]")
        be.state = x
        out["state"] = x
    if stall_s is not None:
        st = float(stall_s)
        if not (0 < st <= 60):
            raise SupervisorError("stall_s must be 0 < stall_s <= 60 s")
        be.stall(st)
        out["stall_s"] = st
    if disturb is not None:
        d = [float(v) for v in disturb]
        if len(d) != 2 or not all(np.isfinite(d)) or not (0 < for_s <= 10):
            raise SupervisorError(
                "disturb must be [tau_arm, tau_pend] in N·m and 0 < for_s <= 10 s"
            )
        be.disturb(*d)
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
