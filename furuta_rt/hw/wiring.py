"""The joint conventions a board backend (the Sensoray 626, the serial
link) hands its C params, from its config section, in one place."""

from __future__ import annotations

import math
from typing import List, Optional, Tuple

from furuta_rt import controllers
from furuta_rt.config.types import Config


def joint_frame(
    cfg: Config, pendulum_at_start: Optional[str], torque_sign: Optional[int]
) -> Tuple[List[float], int, int]:
    """(zero_rad, wrap_q2, torque_sign) of the C params:

    * zero_rad: the angle each counter's zero stands for (the pendulum's pi
      when it hangs at start, q2 being measured from upright);
    * wrap_q2: 1 to wrap q2 into (-pi, pi], 0 for a hanging experiment
      (identification), which would cross the wrap at +-pi;
    * torque_sign: -1 or 1 (1 for a sign not yet calibrated, as a pendulum
      not said to hang is upright)."""
    zero = [0.0, math.pi if pendulum_at_start == "hanging" else 0.0]
    wrap = 0 if controllers.get(cfg.controller.kind).hanging else 1
    return zero, wrap, -1 if torque_sign == -1 else 1
