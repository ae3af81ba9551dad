"""No control: zero torque (a loop that only measures).  csrc/ctrl_none.c."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, Sequence

import numpy as np

from furuta_rt.controllers import analysis
from furuta_rt.controllers.base import ControllerKind, Model, never
from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config


def fill(ctrl: Any, s: Any, model: Model) -> None:
    pass


def checks(cfg: Config, th: Sequence[float]) -> Dict[str, Any]:
    """No controller: the open loop's eigenvalues (viscous friction)."""
    A, _ = analysis.linearize_error_dynamics(th, float(cfg.model.beta), "viscous")
    eig = np.linalg.eigvals(A)
    return {
        "open_loop_eigenvalues": analysis.eig_pairs(eig),
        "verdicts": [
            f"no controller: the open loop (viscous) has max Re eig = "
            f"{float(np.max(eig.real)):.4f} (the upright pendulum is unstable)"
        ],
    }


KIND = ControllerKind(
    name="none",
    c_kind=lib.FR_CTRL_NONE,
    label="no control (zero torque)",
    symbol="none",
    keys={},
    fill=fill,
    singular=never,
    singular_what="",
    checks=checks,
)
