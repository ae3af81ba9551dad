"""The arm PD of identification, pendulum hanging (a "hanging" kind: the tick
skips the upright q2 limit for it).  The law itself: csrc/ctrl_armpd.c."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, Sequence

from furuta_rt.controllers.base import ControllerKind, Key, Model, never
from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config, ControllerArmpd


def fill(ctrl: Any, s: ControllerArmpd, model: Model) -> None:
    ctrl.armpd.kp, ctrl.armpd.kd = s.kp_nm_per_rad, s.kd_nm_s_per_rad


def checks(cfg: Config, th: Sequence[float]) -> Dict[str, Any]:
    """The arm PD of identification: the pendulum hangs, so there is no upright
    region to check; says so."""
    a = cfg.controller.armpd
    return {
        "kp_nm_per_rad": a.kp_nm_per_rad,
        "kd_nm_s_per_rad": a.kd_nm_s_per_rad,
        "verdicts": [
            "arm PD (identification): the pendulum hangs; the q2 limit does not "
            "apply and no upright tuning condition does"
        ],
    }


KIND = ControllerKind(
    name="armpd",
    c_kind=lib.FR_CTRL_ARMPD,
    label="arm PD (identification, pendulum hanging)",
    symbol="PD_arm",
    keys={
        "kp_nm_per_rad": Key(
            "float", 1.2, "arm PD proportional gain, N·m/rad", {"ge": 0, "le": 100}
        ),
        "kd_nm_s_per_rad": Key(
            "float", 0.05, "arm PD derivative gain, N·m·s/rad", {"ge": 0, "le": 10}
        ),
    },
    fill=fill,
    singular=never,
    singular_what="",
    checks=checks,
)
