"""tau_pid, eq. (53): its keys, how they fill the C struct, its tuning checks
(the closed-loop poles of the linearisation) and its cross-field findings.
The law itself: csrc/ctrl_pid.c."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, List, Sequence

import numpy as np

from furuta_rt.controllers import analysis
from furuta_rt.controllers.base import ControllerKind, Issue, Key, Model, never
from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config, ControllerPid


def fill(ctrl: Any, s: ControllerPid, model: Model) -> None:
    ctrl.pid.k_pd = s.k_pd
    ctrl.pid.k_i = s.k_i


def checks(cfg: Config, th: Sequence[float]) -> Dict[str, Any]:
    """tau_pid: ``closed_loop[friction]`` eigenvalues of A_lin - B K_PD and
    ``hurwitz`` for friction none, viscous, full."""
    beta = float(cfg.model.beta)
    k_pd = [float(k) for k in cfg.controller.pid.k_pd]
    out: Dict[str, Any] = {"k_pd": k_pd, "closed_loop": {}, "verdicts": []}
    for fr in ("none", "viscous", "full"):
        eig = analysis.closed_loop_eigenvalues(th, k_pd, beta, fr)
        hur = bool(np.max(eig.real) < 0)
        out["closed_loop"][fr] = {
            "eigenvalues": analysis.eig_pairs(eig),
            "hurwitz": hur,
            "friction_terms": analysis.LIN_FRICTION_TERMS[fr],
        }
        poles = ", ".join(f"{complex(a, b):.3f}".strip("()") for a, b in analysis.eig_pairs(eig))
        out["verdicts"].append(
            f"PD part, linearisation with friction '{fr}': poles of "
            f"A_lin - B K_PD (51) = {poles}: {'Hurwitz' if hur else 'NOT Hurwitz'}"
        )
    return out


def findings(cfg: Config, th: Sequence[float]) -> List[Issue]:
    """The linearisation the gains are designed on holds above the horizontal only."""
    q2_lim = cfg.safety.q2_limit_rad
    if q2_lim < np.pi / 2:
        return []
    return [
        (
            "error",
            "safety.q2_limit_rad",
            q2_lim,
            "< pi/2 rad: beyond that the pendulum is below the horizontal",
        )
    ]


KIND = ControllerKind(
    name="pid",
    c_kind=lib.FR_CTRL_PID,
    label="tau_pid (eq. 53)",
    symbol="τ_pid",
    keys={
        "k_pd": Key(
            "floats",
            [1.62, 8.1, 0.89, 1.18],
            "[k_p1, k_p2] N·m/rad, [k_d1, k_d2] N·m·s/rad of eq. (49)",
            {"length": 4, "ge": -1000, "le": 1000},
        ),
        "k_i": Key(
            "floats",
            [0.17, 1.75],
            "[k_i1, k_i2] N·m/(rad·s) of eq. (53)",
            {"length": 2, "ge": -1000, "le": 1000},
        ),
    },
    fill=fill,
    singular=never,
    singular_what="",
    checks=checks,
    findings=findings,
)
