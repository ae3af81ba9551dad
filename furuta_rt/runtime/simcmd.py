"""The simulated rig's commands (``furuta-rt sim``): push it, place it in a
state, hold joints and release them (a hand on the rig), stall the RT
thread's next read (a stuck driver).  Checked here; carried out by the C
sim backend (``backend.kind: sim``) or by the simulated Sensoray board
(``backend.kind: s626`` with ``backend.s626.library: simulated``), whose
state file the daemon's backend reads through comedi.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from furuta_rt.core import Backend, SimBackend
from furuta_rt.runtime.errors import SupervisorError

NOT_SIMULATED = (
    "sim commands need a simulated rig: backend.kind: sim, or backend.kind: s626 "
    "with backend.s626.library: simulated (the simulated board)"
)


def _board(cfg: Optional[Dict[str, Any]]) -> Any:
    """The simulated board of ``cfg``, or None when it has none."""
    if cfg is None:
        return None
    b = cfg["backend"]
    if b["kind"] != "s626" or b["s626"]["library"] != "simulated":
        return None
    from furuta_rt.hw import simboard

    return simboard.SimBoard(simboard.state_path_for(b["s626"]["device"]))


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
    be: Backend,
    cfg: Optional[Dict[str, Any]] = None,
    *,
    disturb: Optional[Sequence[float]] = None,
    for_s: float = 0.1,
    state: Optional[Sequence[float]] = None,
    stall_s: Optional[float] = None,
    hold: Optional[Sequence[Optional[float]]] = None,
    release: bool = False,
) -> Dict[str, Any]:
    """What was done, as {"state": ..., "hold": ..., "release": ...,
    "stall_s": ..., "disturb": ...}; ``cfg`` finds the simulated board."""
    board = None if isinstance(be, SimBackend) else _board(cfg)
    if not isinstance(be, SimBackend) and board is None:
        raise SupervisorError(NOT_SIMULATED)
    try:
        return _apply(be, board, disturb, for_s, state, stall_s, hold, release)
    except OSError as e:  # the board's state file (SimboardError)
        raise SupervisorError(f"the simulated board did not take it: {e}") from None


def _apply(
    be: Any,
    board: Any,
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
        if board is not None:
            board.set_plant_state(x)
        else:
            be.state = x
        out["state"] = x
    if release:
        if board is not None:
            board.release()
        else:
            be.hold()
        out["release"] = True
    if hold is not None:
        q = _hold_q(hold)
        if board is not None:
            board.hold(q[0], q[1])
        else:
            be.hold(q[0], q[1])
        out["hold"] = q
    if stall_s is not None:
        if board is not None:
            raise SupervisorError(
                "stall is for backend.kind: sim; the simulated board fails the way a "
                "board does (furuta_rt.hw.simboard: inject_insn_fail, inject_vanish)"
            )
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
        if board is not None:
            if max(abs(v) for v in d) > 10:
                raise SupervisorError("disturb on the simulated board: |tau| <= 10 N·m")
            board.push(d[0], d[1], for_s)
        else:
            be.disturb(*d)
        out["disturb"] = d
    return out
