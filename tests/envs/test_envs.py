"""furuta_rt.envs: registration, arguments, check_env, the paper's controllers
through ArmTracking, and the vector environment against single ones and
against the numpy oracle's plant."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from oracle import npref

import furuta_rt.envs  # noqa: F401  (registers the ids)
from furuta_rt.config import ConfigError, load_config
from furuta_rt.engine import experiment

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "configs" / "paper"
IDS = ("FurutaRT/SwingUp-v0", "FurutaRT/Balance-v0", "FurutaRT/ArmTracking-v0")
FAST = {"plant.substeps": 2}


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_without_a_warning(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, overrides=FAST)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_and_first_observation(env_id):
    env = gym.make(env_id, overrides=FAST, control_period_s=0.02)
    obs, info = env.reset(seed=3)
    dim = 6 if "Arm" in env_id else 4
    assert obs.shape == (dim,) and obs.dtype == np.float64
    assert env.action_space.shape == (1,)
    assert env.unwrapped.control_period_s == pytest.approx(0.02)
    assert info["t"] == 0.0 and len(info["plant"]["theta"]) == 9
    # quantised encoders: multiples of 2 pi / 4000
    d = 2 * math.pi / 4000
    assert np.allclose(obs[:2] / d, np.round(obs[:2] / d), atol=1e-6)


def test_an_unknown_override_key_is_named():
    with pytest.raises(ConfigError, match="plant.substepz"):
        gym.make("FurutaRT/Balance-v0", overrides={"plant.substepz": 2})
    with pytest.raises(ConfigError, match="plant.substeps"):
        gym.make("FurutaRT/Balance-v0", overrides={"plant.substeps": 0})
    with pytest.raises(ConfigError, match="safety.tau_max_nm"):
        gym.make("FurutaRT/Balance-v0", overrides=["safety.tau_max_nm=-1"])


@pytest.mark.parametrize("period", [0.0105, 0.0, -0.01, float("nan")])
def test_a_control_period_off_the_tick_is_named(period):
    with pytest.raises(ConfigError, match="control_period_s"):
        gym.make("FurutaRT/Balance-v0", control_period_s=period)


def test_a_config_file_is_the_base():
    env = gym.make("FurutaRT/Balance-v0", config=PAPER / "pid-fast.yaml")
    assert env.unwrapped.cfg.controller.kind == "pid"
    with pytest.raises(ConfigError, match="controller"):
        gym.make("FurutaRT/Balance-v0", controller="fl")


def test_a_hard_limit_terminates_with_its_cause():
    env = gym.make("FurutaRT/Balance-v0", overrides=FAST, control_period_s=0.01)
    env.reset(seed=0)
    for _ in range(1000):
        obs, r, term, trunc, info = env.step(np.array([0.0]))
        if term or trunc:
            break
    assert term and not trunc
    assert info["trip_cause"] == "q2_limit"  # the pendulum fell
    assert abs(obs[1]) > 0.5


def test_time_truncates():
    env = gym.make("FurutaRT/SwingUp-v0", overrides=FAST, episode_s=0.5, control_period_s=0.05)
    env.reset(seed=0)
    n = 0
    while True:
        n += 1
        obs, r, term, trunc, info = env.step(np.array([0.2 * (-1) ** (n // 4)]))
        if term or trunc:
            break
    assert trunc and not term and n == 10 and info["t"] == pytest.approx(0.5)


@pytest.mark.parametrize("kind", ["pid", "ot", "fl"])
def test_the_papers_controllers_through_arm_tracking_give_the_papers_run(kind):
    """controller=kind with a zero action is `furuta-rt run --free-run` of the
    same config, index for index (metrics.py over the same records)."""
    path = PAPER / f"{kind}-slow.yaml"
    env = gym.make("FurutaRT/ArmTracking-v0", config=path, controller=kind, control_period_s=0.01)
    env.reset(seed=0)
    while True:
        obs, r, term, trunc, info = env.step(np.zeros(1))
        if term or trunc:
            break
    assert trunc and not term
    ref = experiment.free_run(load_config(path))
    for key in ("mav_e", "rms_e", "rms_tau", "iae", "ise"):
        assert info["indexes"][key] == ref.indexes[key], key
    recs = env.unwrapped.records()
    assert len(recs) == len(ref.records)
    assert np.array_equal(recs["q1"], ref.records["q1"])


# ---- the vector environment ------------------------------------------------------

RANDOM = {
    "theta": {"box": {"theta5": [0.45, 0.55], "theta1": [0.055, 0.07]}},
    "friction": [0.5, 1.5],
    "delay_ticks": [0, 4],
    "torque_gain": [0.9, 1.1],
    "torque_offset_nm": [-0.01, 0.01],
    "counts_per_rev": [2000, 4000, 8192],
}


@pytest.mark.parametrize("env_id", ["FurutaRT/Balance-v0", "FurutaRT/SwingUp-v0"])
def test_the_vector_env_is_n_single_envs_bit_for_bit(env_id):
    n, seed, steps = 5, 11, 120
    kw = dict(overrides=FAST, control_period_s=0.02, randomize=RANDOM, episode_s=0.6)
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    assert type(venv).__name__ == "FurutaVectorEnv"
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    actions = np.random.default_rng(5).uniform(-1, 1, (steps, n, 1))
    vobs, vinfo = venv.reset(seed=seed)
    sobs = [s.reset(seed=seed + i)[0] for i, s in enumerate(singles)]
    assert np.array_equal(vobs, np.array(sobs))
    done = [False] * n
    ends = 0
    for k in range(steps):
        vobs, vr, vterm, vtrunc, vinfo = venv.step(actions[k])
        for i, s in enumerate(singles):
            if done[i]:  # the vector env's next step resets it (NEXT_STEP)
                o, info = s.reset()
                r, term, trunc = 0.0, False, False
                assert vinfo["_plant"][i]
                assert np.array_equal(vinfo["plant"]["theta"][i], info["plant"]["theta"])
            else:
                o, r, term, trunc, info = s.step(actions[k, i])
            assert np.array_equal(vobs[i], o), (k, i)
            assert vr[i] == r
            assert (vterm[i], vtrunc[i]) == (term, trunc)
            if term:
                assert vinfo["trip_cause"][i] == info["trip_cause"]
            done[i] = term or trunc
            ends += done[i]
    assert ends >= n  # autoresets were exercised


@pytest.mark.parametrize("env_id", ["FurutaRT/SwingUp-v0", "FurutaRT/Balance-v0"])
def test_the_one_call_step_draws_what_the_single_envs_draw(env_id):
    """Not randomised: the vector step and its autoreset are one C call
    (fr_venv_step_auto, the starts drawn in C from each environment's own
    bit generator); still bit for bit the single environments."""
    n, seed, steps = 6, 3, 150
    kw = dict(overrides=FAST, control_period_s=0.02, episode_s=0.5)
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    actions = np.random.default_rng(9).uniform(-1, 1, (steps, n, 1))
    vobs, vinfo = venv.reset(seed=seed)
    sobs = [s.reset(seed=seed + i)[0] for i, s in enumerate(singles)]
    assert np.array_equal(vobs, np.array(sobs))
    done, ends = [False] * n, 0
    for k in range(steps):
        vobs, vr, vterm, vtrunc, vinfo = venv.step(actions[k])
        for i, s in enumerate(singles):
            if done[i]:
                o, info = s.reset()
                r, term, trunc = 0.0, False, False
                assert vinfo["_plant"][i]
                assert np.array_equal(
                    vinfo["plant"]["initial_state"][i], info["plant"]["initial_state"]
                )
            else:
                o, r, term, trunc, info = s.step(actions[k, i])
            assert np.array_equal(vobs[i], o), (k, i)
            assert vr[i] == r and (vterm[i], vtrunc[i]) == (term, trunc)
            if term or trunc:
                assert vinfo["trip_cause"][i] == info["trip_cause"]
            done[i] = term or trunc
            ends += done[i]
    assert ends >= n
    assert venv.unwrapped.engine.rngs.changed is False  # the C draw was the one used


def test_the_vector_env_is_seeded_and_reproducible():
    def run(seed):
        v = gym.make_vec(
            "FurutaRT/Balance-v0",
            num_envs=3,
            vectorization_mode="vector_entry_point",
            overrides=FAST,
            randomize=RANDOM,
        )
        out = [v.reset(seed=seed)[0]]
        for k in range(60):
            out.append(v.step(np.full((3, 1), 0.3 * math.sin(k)))[0])
        return np.array(out)

    assert np.array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


def _oracle_run(theta, beta, x0, torques, substeps, counts, T):
    """The numpy oracle's plant (RK4, ZOH, quantised encoders) under the
    torque of each tick; returns the true state after each tick and the
    measured positions at each tick's start."""
    x = np.array(x0, dtype=float)
    xs, qm = [], []
    for tau in torques:
        qm.append([npref.quantize(x[0], counts), npref.quantize(x[1], counts)])
        x = npref.rk4_step(theta, beta, x, tau, T, substeps)
        xs.append(x.copy())
    return np.array(xs), np.array(qm)


@pytest.mark.parametrize("delay", [0, 3])
def test_the_vector_envs_plant_is_the_oracles(delay):
    """Each environment's true state follows the oracle's RK4 under the torque
    the env's timing defines: zero in the reset tick, then each action (times
    the torque limit, the drawn gain, plus the offset) from the tick after
    the observation it answers, `delay` ticks late."""
    n, P, steps, sub = 3, 5, 40, 2
    rnd = {
        "theta": {"box": {"theta5": [0.45, 0.55]}},
        "friction": [0.5, 1.5],
        "delay_ticks": [delay, delay],
        "torque_gain": [0.8, 1.2],
        "torque_offset_nm": [-0.02, 0.02],
    }
    venv = gym.make_vec(
        "FurutaRT/ArmTracking-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        overrides={"plant.substeps": sub, "safety.q2_limit_rad": 3.1},
        control_period_s=P * 0.001,
        randomize=rnd,
    )
    obs0, info = venv.reset(seed=2)
    tau_max = venv.unwrapped.engine.tau_max_nm
    acts = np.random.default_rng(0).uniform(-0.02, 0.02, (steps, n, 1))
    states, obs = [], [obs0]
    for k in range(steps):
        o, r, term, trunc, _ = venv.step(acts[k])
        assert not (term.any() or trunc.any())
        obs.append(o)
        states.append(venv.unwrapped.engine.out["x"].copy())
    for i in range(n):
        p = {k: v[i] for k, v in info["plant"].items()}
        cmd = [0.0] + [float(a) * tau_max for a in acts[:, i, 0] for _ in range(P)]
        applied = [cmd[k - delay] if k >= delay else 0.0 for k in range(len(cmd))]
        torques = [p["torque_gain"] * t + p["torque_offset_nm"] for t in applied]
        xs, qm = _oracle_run(
            p["theta"], p["beta"], p["initial_state"], torques, sub, int(p["counts_per_rev"]), 0.001
        )
        got = np.array([s[i] for s in states])
        want = xs[P::P]  # after the reset tick and each step's P ticks
        assert np.allclose(got, want, rtol=1e-9, atol=1e-10), np.abs(got - want).max()
        # the observation: the positions measured at the start of each step's
        # last tick (tick j P), the reset tick's first
        got_q = np.array([o[i][:2] for o in obs])
        assert np.allclose(got_q, qm[0::P][: steps + 1], rtol=0, atol=1e-12)


def test_same_step_autoreset_returns_the_final_observation_in_info():
    kw = dict(overrides=FAST, control_period_s=0.02, episode_s=0.2)
    nxt = gym.make_vec(
        "FurutaRT/SwingUp-v0", num_envs=3, vectorization_mode="vector_entry_point", **kw
    )
    same = gym.make_vec(
        "FurutaRT/SwingUp-v0",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep",
        **kw,
    )
    assert same.metadata["autoreset_mode"].value == "SameStep"
    a = np.full((3, 1), 0.01)
    nxt.reset(seed=0)
    same.reset(seed=0)
    for k in range(10):
        o1, r1, te1, tr1, i1 = nxt.step(a)
        o2, r2, te2, tr2, i2 = same.step(a)
        assert np.array_equal(r1, r2) and np.array_equal(tr1, tr2)
    assert tr2.all()  # 10 steps of 0.02 s: the time limit
    assert np.array_equal(i2["final_obs"], o1)
    o3, *_ = nxt.step(a)  # NEXT_STEP: the reset comes now, the same draw
    assert np.array_equal(o3, o2)


def test_a_non_finite_action_trips_the_tick_with_zero_torque():
    env = gym.make("FurutaRT/Balance-v0", overrides=FAST, disable_env_checker=True)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.array([np.nan]))
    assert term and info["trip_cause"] == "nonfinite"
    recs_env = gym.make(
        "FurutaRT/Balance-v0", overrides=FAST, record=True, disable_env_checker=True
    )
    recs_env.reset(seed=0)
    recs_env.step(np.array([np.inf]))
    rec = recs_env.unwrapped.records()
    assert rec["tau"][-1] == 0.0 and len(rec) == 2  # the reset tick, the tripping tick
