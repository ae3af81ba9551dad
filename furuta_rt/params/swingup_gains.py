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
"""

from __future__ import annotations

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
