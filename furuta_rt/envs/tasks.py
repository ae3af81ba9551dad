"""The three tasks: their start, observation, reward and end (docs/envs.md).

A task is plain data and numpy functions over arrays of environments, so the
single environment and the vector environment compute the same numbers the
same way (the single one is the vector one with one row).

Observation, all from the last tick's record (what the controller saw):
``[q1_m, q2_m, dq1_est, dq2_est]`` (rad, rad/s; q2 from upright, wrapped
into (-pi, pi]), and for ArmTracking ``[qd1, dqd1]`` after them (rad,
rad/s).  Action: ``a`` in [-1, 1], the torque ``a * safety.tau_max_nm``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Tuple

import numpy as np

from furuta_rt.config.types import Config

Box4 = Tuple[Tuple[float, float], ...]


@dataclass(frozen=True)
class Task:
    name: str
    #: the start: (lo, hi) per coordinate of q1, q2, dq1, dq2, around the
    #: config's plant.initial_state (None: that state, as configured)
    start: Any
    #: the configured safety.q2_limit_rad ends an episode (upright tasks)
    q2_limit: bool
    #: the reference in the observation, the config's controller allowed
    tracking: bool
    episode_s: float  #: default length; ArmTracking: experiment.duration_s

    @property
    def obs_dim(self) -> int:
        return 6 if self.tracking else 4


SWING_UP = Task(
    "SwingUp",
    ((-0.05, 0.05), (math.pi - 0.1, math.pi + 0.1), (-0.05, 0.05), (-0.05, 0.05)),
    False,
    False,
    5.0,
)
BALANCE = Task(
    "Balance",
    ((-0.1, 0.1), (-0.05, 0.05), (-0.05, 0.05), (-0.05, 0.05)),
    True,
    False,
    5.0,
)
ARM_TRACKING = Task("ArmTracking", None, True, True, math.nan)
TASKS = {t.name: t for t in (SWING_UP, BALANCE, ARM_TRACKING)}

#: the reward of a step (computed in C, csrc/vecenv.h), from the step's last
#: tick: r = w0 + w1 (1 + cos q2)/2 - w2 q1^2 - w3 q2^2 - w4 (qd1 - q1)^2 - w5 a^2,
#: a the action clipped to [-1, 1] (docs/envs.md)
REWARD_W = {
    "SwingUp": (0.0, 1.0, 0.05, 0.0, 0.0, 0.01),
    "Balance": (1.0, 0.0, 0.1, 4.0, 0.0, 0.01),
    "ArmTracking": (1.0, 0.0, 0.0, 10.0, 10.0, 0.01),
}


#: the bound of the observed speeds and reference (rad/s, rad): far beyond what
#: the rig reaches (a speed estimate in a tripping tick may be past its limit)
OBS_BOUND = 1e4


def bounds(task: Task, cfg: Config) -> Tuple[np.ndarray, np.ndarray]:
    """The observation space's bounds: q2 in [-pi, pi]; q1 within the arm's
    limit plus 1 rad (the tripping tick is observed), OBS_BOUND without one;
    the speeds and the reference within OBS_BOUND."""
    q1_lim = float(cfg.safety.q1_limit_rad)
    q1 = q1_lim + 1.0 if q1_lim > 0 else OBS_BOUND
    hi = [q1, math.pi, OBS_BOUND, OBS_BOUND] + ([OBS_BOUND, OBS_BOUND] if task.tracking else [])
    high = np.array(hi, dtype=np.float64)
    return -high, high


class Start:
    """A task's start for a config: uniform in the task's box around
    plant.initial_state (SwingUp: around hanging, q2 = pi)."""

    def __init__(self, task: Task, cfg: Config) -> None:
        s = cfg.plant.initial_state
        base = np.array([s.q1_rad, s.q2_rad, s.dq1_rad_s, s.dq2_rad_s], dtype=float)
        if task is SWING_UP:  # plant.initial_state's q2 is not the task's
            base[1] = 0.0
        self.fixed = task.start is None
        box = np.zeros((4, 2)) if self.fixed else np.array(task.start, dtype=float)
        self.lo = base + box[:, 0]
        self.span = box[:, 1] - box[:, 0]

    def draw(self, rng: np.random.Generator) -> Tuple[float, ...]:
        if self.fixed:
            return tuple(self.lo.tolist())
        return tuple((self.lo + self.span * rng.random(4)).tolist())
