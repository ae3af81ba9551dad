"""N environments stepped in one call into C: :class:`FurutaVectorEnv`, a
``gymnasium.vector.VectorEnv`` (``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")``).

Autoreset is Gymnasium's default, ``AutoresetMode.NEXT_STEP``: the step after
an environment's episode ended resets it (its action is ignored; reward 0,
terminated and truncated False) and returns its first observation.  With
``autoreset_mode="SameStep"`` the step that ends an episode resets it at once:
it returns the next episode's first observation, the last one in
``info["final_obs"]`` (what stable-baselines3's VecEnv expects).  Seeds:
``reset(seed=s)`` seeds environment i with ``s + i`` (a list: one each), as
SyncVectorEnv does, so environment i is the single environment reset with
seed ``s + i`` and then, after each of its episodes, reset without one.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from furuta_rt.config import ConfigError
from furuta_rt.core import ffi, lib

from . import tasks
from .engine import NO_CAUSE, Engine, cause_names, plant_info


class FurutaVectorEnv(VectorEnv):
    """``num_envs`` environments of one task (the arguments of
    :class:`furuta_rt.envs.env.FurutaEnv`), stepped together in C."""

    metadata: Dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        task: str = "Balance",
        config: Any = None,
        overrides: Any = None,
        control_period_s: float = 0.01,
        randomize: Any = None,
        controller: Optional[str] = None,
        episode_s: Optional[float] = None,
        render_mode: Optional[str] = None,
        autoreset_mode: Union[str, AutoresetMode] = AutoresetMode.NEXT_STEP,
    ) -> None:
        if task not in tasks.TASKS:
            raise ConfigError("task", task, "one of " + ", ".join(tasks.TASKS))
        t = tasks.TASKS[task]
        self.task = t
        modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
        mode = next((m for m in modes if autoreset_mode in (m, m.value)), None)
        if mode is None:
            raise ConfigError("autoreset_mode", autoreset_mode, "NextStep or SameStep")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.engine = Engine(
            t, num_envs, config, overrides, control_period_s, randomize, controller, episode_s
        )
        self.cfg = self.engine.cfg
        self.num_envs = self.engine.n
        lo, hi = tasks.bounds(t, self.cfg)
        self.single_observation_space = spaces.Box(lo, hi, dtype=np.float64)
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        # the C output rows as doubles: the observation is their first columns
        self._rows = self.engine.out.view(np.float64).reshape(self.num_envs, -1)
        self._dim = t.obs_dim
        # views of the output rows, made once (the buffer lives with the engine)
        out = self.engine.out
        self._reward = self._rows[:, ffi.offsetof("fr_venv_out", "reward") // 8]
        self._state, self._trunc, self._cause = out["state"], out["truncated"], out["trip_cause"]
        # the autoreset flags and the ends as bools over C bytes (step_auto)
        n = self.num_envs
        self._needs_c, self._term_c, self._trunc_c = (ffi.new("uint8_t[]", n) for _ in range(3))
        self._needs_reset = np.frombuffer(ffi.buffer(self._needs_c), dtype=np.bool_)
        self._term = np.frombuffer(ffi.buffer(self._term_c), dtype=np.bool_)
        self._trunc_b = np.frombuffer(ffi.buffer(self._trunc_c), dtype=np.bool_)
        self._started = False

    def reset(
        self,
        *,
        seed: Union[None, int, Sequence[Optional[int]]] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        n = self.num_envs
        if seed is None:
            seeds: List[Optional[int]] = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ConfigError("seed", seed, f"an integer or {n} seeds")
        if seed is not None or not self._started:
            for i, s in enumerate(seeds):
                self.engine.rngs[i], _ = seeding.np_random(s)
            self._np_random_seed = seeds[0]
        self.engine.reset_many(np.arange(n))
        self._needs_reset[:] = False
        self._started = True
        info = {"plant": plant_info(self.engine), "_plant": np.ones(n, dtype=bool)}
        return self._rows[:, : self._dim].copy(), info

    def step(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """The autoreset and the step in one C call (Engine.step_auto), the
        Python kept to the copies the caller gets and, when something reset
        or ended, the info (the Python share of a vector step, #25)."""
        e = self.engine
        if isinstance(actions, np.ndarray):
            e.act[:] = actions.reshape(self.num_envs)
        else:
            e.act[:] = np.reshape(actions, self.num_envs)
        m = e.step_auto(self._needs_c, self._term_c, self._trunc_c)  # reads, never writes
        if m < 0:
            return self._step_python(actions)
        reward = self._reward.copy()
        terminated = self._term.copy()
        truncated = self._trunc_b.copy()
        info: Dict[str, Any] = {}
        if m:  # a reset's row: reward 0, running, t = 0
            info["plant"] = plant_info(e)
            info["_plant"] = self._needs_reset.copy()
        return self._ends((reward, info), terminated, truncated)

    def _ends(
        self,
        reward_info: Tuple[np.ndarray, Dict[str, Any]],
        terminated: np.ndarray,
        truncated: np.ndarray,
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """The ended environments' causes, SameStep's reset, the next autoreset."""
        e = self.engine
        reward, info = reward_info
        ended = terminated | truncated
        obs = self._rows[:, : self._dim].copy()
        idx = ended.nonzero()[0]
        if len(idx):
            # the causes' names by one table lookup ("" where nothing ended)
            info["trip_cause"] = cause_names(np.where(ended, self._cause, NO_CAUSE))
            info["_trip_cause"] = ended
            if self.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP:
                # reset now: the final observation in info, the first one returned
                info["final_obs"] = obs
                info["_final_obs"] = ended
                e.reset_many(idx)
                obs = self._rows[:, : self._dim].copy()
                info["plant"] = plant_info(e)
                info["_plant"] = ended.copy()
                ended = np.zeros_like(ended)
        self._needs_reset[:] = ended
        return obs, reward, terminated, truncated, info

    def _step_python(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """The step with its autoreset from Python (a generator without
        numpy's ctypes interface)."""
        e = self.engine
        if isinstance(actions, np.ndarray):
            e.act[:] = actions.reshape(self.num_envs)
        else:
            e.act[:] = np.reshape(actions, self.num_envs)
        resets = self._needs_reset
        reset_idx = resets.nonzero()[0]
        if len(reset_idx):
            e.reset_many(reset_idx)
            e.step(~resets)
        else:
            e.step()
        reward = self._reward.copy()
        terminated = self._state != lib.FR_STATE_ENGAGED
        truncated = self._trunc != 0
        info: Dict[str, Any] = {}
        if len(reset_idx):  # a reset's row: reward 0, running, t = 0
            info["plant"] = plant_info(e)
            info["_plant"] = resets.copy()
        return self._ends((reward, info), terminated, truncated)
