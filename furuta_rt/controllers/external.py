"""The external torque (an agent on the rig writes it; furuta_rt/rig): a
"hanging" kind whose torque is the newest action in the daemon's action slot,
until no new one came for ``controller.external.stale_s``; then zero torque
and the trip ``action_stale``.  The law: csrc/ctrl_external.c; the slot:
csrc/action.h (docs/envs.md, "On the rig"; docs/safety.md)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Dict, Sequence

from furuta_rt.controllers.base import ControllerKind, Key, Model, never
from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config, ControllerExternal


def stale_ticks(stale_s: float, period_s: float) -> int:
    """The bound in ticks: the smallest whole number of periods that covers
    stale_s (at least one)."""
    return max(1, math.ceil(stale_s / period_s - 1e-9))


def fill(ctrl: Any, s: ControllerExternal, model: Model) -> None:
    ctrl.ext.stale_ticks = stale_ticks(float(s.stale_s), model.period_s)


def checks(cfg: Config, th: Sequence[float]) -> Dict[str, Any]:
    """Nothing to tune: the torque is the agent's; says what bounds it."""
    e = cfg.controller.external
    return {
        "stale_s": e.stale_s,
        "verdicts": [
            "external torque: the agent's action, clamped at safety.tau_max_nm in the "
            f"tick; no new action for {e.stale_s:g} s trips action_stale (zero torque)"
        ],
    }


KIND = ControllerKind(
    name="external",
    c_kind=lib.FR_CTRL_EXTERNAL,
    label="external torque (an agent through the action slot)",
    symbol="τ_ext",
    keys={
        "stale_s": Key(
            "float",
            0.1,
            "no new action for longer than this trips action_stale (zero torque), s; "
            "rounded up to whole loop periods",
            {"gt": 0, "le": 10},
        ),
    },
    fill=fill,
    singular=never,
    singular_what="",
    checks=checks,
)
