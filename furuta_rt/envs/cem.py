"""A small learner in numpy alone: the cross-entropy method over a linear
policy ``a = clip(K @ obs, -1, 1)``, each generation's candidates evaluated
side by side in one vector environment (csrc/vecenv.c).

It is the suite's proof that the environments can be learned from (balance
from near upright, tests/envs/test_learning.py), and a baseline for RL
libraries: deterministic for a seed (common random numbers: every
candidate of a generation meets the same starts).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List

import numpy as np

from .vector import FurutaVectorEnv


@dataclass
class CemResult:
    gain: np.ndarray  #: K of the best mean (action per observation unit)
    history: List[float] = field(default_factory=list)  #: the mean elite return per generation
    episodes: int = 0  #: episodes run
    env_steps: int = 0  #: environment steps run


def rollout(venv: FurutaVectorEnv, gains: np.ndarray, seed: int, steps: int) -> np.ndarray:
    """The return of each environment's first episode (up to ``steps``
    steps) under its own linear gain (rows of ``gains``)."""
    obs, _ = venv.reset(seed=seed)
    alive = np.ones(venv.num_envs, dtype=bool)
    ret = np.zeros(venv.num_envs)
    for _ in range(steps):
        a = np.clip(np.einsum("ij,ij->i", gains, obs), -1.0, 1.0)[:, None]
        obs, r, term, trunc, _ = venv.step(a)
        ret += np.where(alive, r, 0.0)
        alive &= ~(term | trunc)
        if not alive.any():
            break
    return ret


def train(
    env_kwargs: Dict[str, Any],
    task: str = "Balance",
    generations: int = 12,
    population: int = 24,
    starts: int = 2,
    elite: int = 6,
    steps: int = 200,
    init_std: float = 1.0,
    seed: int = 0,
) -> CemResult:
    """CEM over K: each generation draws ``population`` gains from N(mean,
    std^2), runs each from ``starts`` seeded starts, refits mean and std to
    the ``elite`` best mean returns."""
    rng = np.random.default_rng(seed)
    venv = FurutaVectorEnv(population * starts, task=task, **env_kwargs)
    dim = venv.task.obs_dim
    mean, std = np.zeros(dim), np.full(dim, init_std)
    res = CemResult(mean)
    for g in range(generations):
        cand = mean + std * rng.standard_normal((population, dim))
        gains = np.repeat(cand, starts, axis=0)
        ret = rollout(venv, gains, seed + 1000 * g, steps).reshape(population, starts).mean(axis=1)
        best = np.argsort(ret)[::-1][:elite]
        mean = cand[best].mean(axis=0)
        std = cand[best].std(axis=0) + 1e-3
        res.history.append(float(ret[best].mean()))
        res.episodes += population * starts
        res.env_steps += population * starts * steps
    res.gain = mean
    venv.close()
    return res


def evaluate(env: Any, gain: np.ndarray, seeds: List[int]) -> Dict[str, Any]:
    """Run the linear policy on a single environment from each seed: how many
    episodes ran to their time limit (not terminated by a hard limit)."""
    ok = 0
    causes = []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        while True:
            a = np.clip(gain @ obs, -1.0, 1.0)
            obs, r, term, trunc, info = env.step(np.array([a]))
            if term or trunc:
                break
        ok += bool(trunc and not term)
        causes.append(info.get("trip_cause", "none"))
    return {"episodes": len(seeds), "completed": ok, "causes": causes}
