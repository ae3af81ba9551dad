"""It learns: the cross-entropy method (numpy only) finds a linear policy that
balances the pendulum from near upright, seeded and deterministic."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import furuta_rt.envs  # noqa: F401
from furuta_rt.envs import cem

# the filtered derivative (50 Hz) as the velocity estimate: at a 10 ms policy
# period the raw difference of 1 ms is one count or none (1.57 rad/s steps)
OV = {"plant.substeps": 1, "velocity.method": "filtered"}


def test_cem_learns_to_balance_from_near_upright():
    kw = dict(overrides=OV, control_period_s=0.01, episode_s=2.0)
    res = cem.train(kw, generations=12, population=24, starts=2, seed=0)
    again = cem.train(kw, generations=12, population=24, starts=2, seed=0)
    assert np.array_equal(res.gain, again.gain)  # deterministic for a seed
    # the zero policy falls within about half a second (about 45 of 200 steps)
    assert res.history[-1] > 199.0 and res.history[-1] > res.history[0]
    env = gym.make("FurutaRT/Balance-v0", overrides=OV, control_period_s=0.01, episode_s=5.0)
    zero = cem.evaluate(env, np.zeros(4), [1, 2])
    assert zero["completed"] == 0 and set(zero["causes"]) == {"q2_limit"}
    # 5 s episodes (2.5 times the training length) from 20 other starts
    out = cem.evaluate(env, res.gain, list(range(100, 120)))
    assert out["completed"] == 20, out
