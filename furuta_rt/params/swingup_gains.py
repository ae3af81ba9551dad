"""The swing-up's rig-dependent gains, derived from the controllers' model
where the config leaves them null (docs/swing-up.md, "What the user
chooses"): an identified rig gets them from its own theta, no hand tuning.

* ``swing_up.k_energy`` (null): the energy term saturates (at
  ``accel_max_rad_s2``) once the energy error exceeds
  :data:`K_ENERGY_SWING_FRACTION` of the pendulum's swing energy 2·theta5:
  k_E = a_max / (fraction · 2 theta5).  Table I: 985 (rad/s²)/J.
* ``swing_up.catch_q2_rad`` (null): :data:`CATCH_FRACTION` of the bound the
  caught pendulum must stay within (the fall-back bound, or the q2 limit),
  at most :data:`CATCH_Q2_MAX_RAD`: a catch leaves the controller room
  before the bound, which on a rig whose theta4/theta3 is near 1 is small
  (tau_fl's region arccos(theta4/theta3)).

And one figure of the rig: :func:`bottom_torque_nm`, the torque a partial
feedback linearisation needs to hold the arm against the pendulum on its
last swing (the swing-up's law until issue 24's third pass; the torque law
does not hold the arm, and catches rigs at 1.7 x the limit: docs/swing-up.md).
"""

from __future__ import annotations

import math
from typing import Sequence

from furuta_rt.config.types import Config

K_ENERGY_SWING_FRACTION = 0.015
CATCH_FRACTION = 0.6
CATCH_Q2_MAX_RAD = 0.35


def bound_q2(cfg: Config) -> float:
    """The |q2| a caught pendulum must stay within: the fall-back bound
    (null: safety.q2_limit_rad)."""
    fb = cfg.swing_up.fall_back_q2_rad
    return float(cfg.safety.q2_limit_rad if fb is None else fb)


def k_energy(cfg: Config) -> float:
    k = cfg.swing_up.k_energy
    if k is not None:
        return float(k)
    theta5 = float(cfg.model.theta5)
    return float(cfg.swing_up.accel_max_rad_s2) / (K_ENERGY_SWING_FRACTION * 2.0 * theta5)


def catch_q2(cfg: Config) -> float:
    c = cfg.swing_up.catch_q2_rad
    if c is not None:
        return float(c)
    return min(CATCH_Q2_MAX_RAD, CATCH_FRACTION * bound_q2(cfg))


#: max over q2 of |sin q2 (2 - 3 cos q2)| (at q2 = 2.16 rad, 124 deg from upright)
_BOTTOM_SHAPE = max(
    abs(math.sin(q) * (2.0 - 3.0 * math.cos(q))) for q in (i * math.pi / 2000 for i in range(2001))
)


def bottom_torque_nm(theta: Sequence[float]) -> float:
    """The torque (N·m) that holds the arm still (ddq1 = 0) against the
    pendulum on the swing that reaches upright (E = 0, the arm at rest),
    at its largest along the swing, friction left out: from eq. (1) with
    dq2^2 = 2 theta5 (1 - cos q2) / theta4 it is theta3 theta5 / theta4 *
    |sin q2 (2 - 3 cos q2)|, at most 3.05 theta3 theta5 / theta4 (2.19 N·m for
    Table I).  Above the torque limit a PFL saturates through the bottom of
    the swing, holds the arm against the pendulum's reaction (tau dq1 < 0)
    and the energy it pumps in the upper half goes out there: why the
    swing-up works in torque instead (csrc/ctrl_swingup.c)."""
    return float(theta[2] * theta[4] / theta[3] * _BOTTOM_SHAPE)
