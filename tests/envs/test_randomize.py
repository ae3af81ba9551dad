"""Domain randomisation: checked ranges, seeded draws, draws reported and used."""

from __future__ import annotations

import json

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import furuta_rt.envs  # noqa: F401
from furuta_rt.config import ConfigError


def make(randomize, **kw):
    return gym.make(
        "FurutaRT/Balance-v0", overrides={"plant.substeps": 1}, randomize=randomize, **kw
    )


@pytest.mark.parametrize(
    "randomize, named",
    [
        ({"theta": {"box": {"theta5": [-0.1, 0.5]}}}, "randomize.theta.box.theta5"),
        ({"theta": {"box": {"theta5": [0.6, 0.5]}}}, "randomize.theta.box.theta5"),
        ({"theta": {"box": {"theta10": [0.1, 0.2]}}}, "randomize.theta.box.theta10"),
        ({"theta": {"box": {"theta2": [0.01, 101]}}}, "randomize.theta.box.theta2"),
        ({"counts_per_rev": [4000, -1]}, "randomize.counts_per_rev"),
        ({"delay_ticks": [0, 64]}, "randomize.delay_ticks"),
        ({"delay_ticks": [0.5, 2]}, "randomize.delay_ticks"),
        ({"torque_gain": [-1, 1]}, "randomize.torque_gain"),
        ({"torque_offset_nm": [-20, 0]}, "randomize.torque_offset_nm"),
        ({"friction": [0.5]}, "randomize.friction"),
        ({"initial_state": {"q2_rad": [0, 7]}}, "randomize.initial_state.q2_rad"),
        ({"initial_state": {"q3_rad": [0, 1]}}, "randomize.initial_state.q3_rad"),
        ({"mass": [1, 2]}, "randomize.mass"),
        ({"theta": {"identify": "/nonexistent.json"}}, "randomize.theta.identify"),
    ],
)
def test_a_range_outside_its_bounds_is_named(randomize, named):
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        make(randomize)


def test_draws_are_seeded_reported_and_within_their_ranges():
    rnd = {
        "theta": {"box": {"theta5": [0.45, 0.55]}},
        "friction": [0.5, 1.5],
        "counts_per_rev": [1000, 8192],
        "delay_ticks": [1, 3],
        "torque_gain": [0.9, 1.1],
        "torque_offset_nm": [-0.01, 0.01],
        "initial_state": {"q2_rad": [0.1, 0.2]},
    }
    env = make(rnd)
    a = [env.reset(seed=7)[1]["plant"] for _ in range(1)] + [
        env.reset()[1]["plant"] for _ in range(30)
    ]
    b = [env.reset(seed=7)[1]["plant"]] + [env.reset()[1]["plant"] for _ in range(30)]
    assert a == b
    th5 = [p["theta"][4] for p in a]
    assert all(0.45 <= v <= 0.55 for v in th5) and len(set(th5)) == len(th5)
    assert {p["counts_per_rev"] for p in a} == {1000, 8192}
    assert {p["delay_ticks"] for p in a} == {1, 2, 3}
    assert all(0.1 <= p["initial_state"][1] <= 0.2 for p in a)
    # friction scales theta6..9 together from the nominal
    nom = np.array(env.unwrapped.engine.nominal.theta)
    f = np.array(a[0]["theta"][5:9]) / nom[5:9]
    assert np.allclose(f, f[0]) and 0.5 <= f[0] <= 1.5


def test_theta_from_an_identify_result(tmp_path):
    theta = [0.0619, 0.0149, 0.0185, 0.0131, 0.5076, 0.0083, 0.0007, 0.0188, 0.0087]
    std = [1e-3, 1e-4, 2e-4, 1e-4, 5e-3, 1e-4, 1e-4, 1e-3, 1e-3]
    p = tmp_path / "identify.json"
    p.write_text(json.dumps({"theta": theta, "theta_std": std, "other": 1}))
    env = make({"theta": {"identify": str(p), "sigmas": 2.0}})
    draws = np.array([env.reset(seed=s)[1]["plant"]["theta"] for s in range(400)])
    z = (draws - theta) / (2.0 * np.array(std))
    assert (draws > 0).all()  # redrawn within the bounds (theta7's std is large)
    assert np.abs(z[:, [0, 4]].mean(axis=0)).max() < 0.2
    assert np.allclose(z[:, [0, 4]].std(axis=0), 1.0, atol=0.15)
    p.write_text(json.dumps({"theta": theta[:8], "theta_std": std}))
    with pytest.raises(ConfigError, match=r"randomize\.theta\.identify"):
        make({"theta": {"identify": str(p)}})


def test_the_drawn_gain_and_delay_act_on_the_plant():
    """A delay of d ticks: the arm starts moving d ticks later; a gain of 0:
    the action has no effect (the offset alone acts)."""

    def arm_after(rnd, steps=3):
        env = gym.make(
            "FurutaRT/ArmTracking-v0",
            overrides={"plant.substeps": 1, "plant.counts_per_rev": 0},
            control_period_s=0.001,
            randomize=rnd,
        )
        env.reset(seed=0)
        for _ in range(steps):
            env.step(np.array([0.1]))
        return env.unwrapped.state()

    assert arm_after({"delay_ticks": [3, 3]})[2] == 0.0  # dq1 still zero after 3 ticks
    assert arm_after({"delay_ticks": [2, 2]})[2] > 0.0
    assert arm_after({"torque_gain": [0.0, 0.0]})[2] == 0.0
    assert arm_after({"torque_gain": [0.0, 0.0], "torque_offset_nm": [0.01, 0.01]})[2] > 0.0
