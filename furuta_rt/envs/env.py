"""One environment: :class:`FurutaEnv`, a ``gymnasium.Env`` over the C tick.

The step is kept short on the Python side (cffi fields read directly, the
observation a copy of the first doubles of the C output row; the reward and
the time limit are the C step's): tools/bench_envs.py measures what it adds to the ticks.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Tuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from furuta_rt.core import ffi, lib

from . import tasks
from .engine import Engine, cause_name


class FurutaEnv(gym.Env):
    """A Furuta pendulum task on the project's tick (docs/envs.md).

    ``task``: "SwingUp", "Balance" or "ArmTracking"; ``config``: a project
    config file (None: the defaults); ``overrides``: dotted keys as for
    ``--set`` ({"plant.substeps": 2} or ["plant.substeps=2"]);
    ``control_period_s``: the action's hold, a multiple of loop.period_s;
    ``randomize``: domain randomisation (:mod:`furuta_rt.envs.randomize`);
    ``controller`` (ArmTracking): "fl", "pid" or "ot" runs that controller of
    the config in the tick with the action added to its torque;
    ``episode_s``: the time limit (ArmTracking: experiment.duration_s);
    ``record``: keep every tick's record and report the paper's indexes at
    the episode's end (ArmTracking's default)."""

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        task: str = "Balance",
        config: Any = None,
        overrides: Any = None,
        control_period_s: float = 0.01,
        randomize: Any = None,
        controller: Optional[str] = None,
        episode_s: Optional[float] = None,
        record: Optional[bool] = None,
        render_mode: Optional[str] = None,
    ) -> None:
        if task not in tasks.TASKS:
            from furuta_rt.config import ConfigError

            raise ConfigError("task", task, "one of " + ", ".join(tasks.TASKS))
        t = tasks.TASKS[task]
        self.task = t
        self.record = t.tracking if record is None else bool(record)
        self.engine = Engine(
            t, 1, config, overrides, control_period_s, randomize, controller, episode_s, self.record
        )
        self.cfg = self.engine.cfg
        lo, hi = tasks.bounds(t, self.cfg)
        self.observation_space = spaces.Box(lo, hi, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.render_mode = render_mode
        self._o = self.engine._out_c[0]  # the row's fields (engine keeps it alive)
        self._obs = np.frombuffer(ffi.buffer(self.engine._out_c, 8 * t.obs_dim), dtype=np.float64)
        self._act = self.engine._act_c
        self._records: List[np.ndarray] = []
        self._done = True

    # -- gymnasium.Env ---------------------------------------------------------
    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed)
        self.engine.rngs[0] = self.np_random
        plant = self.engine.reset(0)
        self._done = False
        if self.record:
            self._records = [self.engine._rec1.copy()]
        info: Dict[str, Any] = {"t": self._o.t, "plant": plant.as_info()}
        return self._obs.copy(), info

    def step(self, action: Any) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        e = self.engine
        self._act[0] = float(action[0]) if hasattr(action, "__len__") else float(action)
        lib.fr_venv_step(e._v, self._act, ffi.NULL, e._out_c, e._recs_ptr)
        o = self._o
        r = o.reward
        terminated = o.state != lib.FR_STATE_ENGAGED
        t = o.t
        truncated = bool(o.truncated)
        info: Dict[str, Any] = {"t": t}
        if self.record:
            self._records.append(e.env_records(0))
        if terminated or truncated:
            self._done = True
            info["trip_cause"] = cause_name(o.trip_cause)
            if self.record:
                info["indexes"] = self.indexes()
        return self._obs.copy(), r, terminated, truncated, info

    # -- extras ----------------------------------------------------------------
    def records(self) -> np.ndarray:
        """Every tick's record of the episode so far (record=True)."""
        if not self._records:
            return np.zeros(0, dtype=self.engine._rec1.dtype)
        return np.concatenate(self._records)

    def indexes(self) -> Dict[str, Any]:
        """The paper's indexes (engine/metrics.py) of the episode so far, over
        experiment.window_s, as `furuta-rt run` judges a run."""
        from furuta_rt.engine import experiment

        t1, t2 = self.cfg.experiment.window_s
        return experiment.safe_indexes(experiment.run_window(self.cfg, self.records()), t1, t2)

    def state(self) -> np.ndarray:
        """The true state [q1 q2 dq1 dq2] (the simulator's; not observed)."""
        return self.engine.state(0)

    @property
    def control_period_s(self) -> float:
        return self.engine.control_period_s
