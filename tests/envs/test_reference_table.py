"""The vector environment's reference q_d1(t), tabulated once for all its
loops (csrc/vecenv.c, ref_table): what each tick observes is q_d1 at its
trajectory time, as the tick's own evaluation gives it, also for a loop
reset with another reference than the table's."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import furuta_rt.envs  # noqa: F401  (registers the ids)
from furuta_rt.core import ffi, lib

A, W, OFF = 0.4, 2.5, 0.1
REF = {
    "reference.amplitude_rad": A,
    "reference.omega_rad_s": W,
    "reference.offset_rad": OFF,
    "plant.substeps": 1,
}


def make(n, period, **kw):
    return gym.make_vec(
        "FurutaRT/ArmTracking-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        overrides=REF,
        control_period_s=period,
        **kw,
    )


def q_d1(t, a=A):
    """q_d1 = offset + a sin(w t) and its derivative (numpy)."""
    t = np.asarray(t, dtype=float)
    return OFF + a * np.sin(W * t), a * W * np.cos(W * t)


def test_the_observed_reference_is_q_d1_at_the_trajectory_time():
    """Over episodes that end (the pendulum falls, or the time limit) and
    restart at different steps, each observation's reference is q_d1 at its
    tick's t (0 at each reset)."""
    venv = make(3, 0.007, episode_s=0.3)
    obs, _ = venv.reset(seed=4)
    eng = venv.unwrapped.engine
    rng = np.random.default_rng(1)
    seen_t = set()
    for _ in range(150):
        t = eng.out["t"].copy()
        want_q, want_dq = q_d1(t)
        assert np.allclose(obs[:, 4], want_q, rtol=0, atol=1e-12), (t, obs[:, 4] - want_q)
        assert np.allclose(obs[:, 5], want_dq, rtol=0, atol=1e-12), (t, obs[:, 5] - want_dq)
        seen_t.update(np.round(t, 6).tolist())
        obs, *_ = venv.step(rng.uniform(-0.05, 0.05, (3, 1)))
    assert 0.0 in seen_t and max(seen_t) >= 0.29  # resets and whole episodes were seen
    venv.close()


def test_a_loop_reset_with_another_reference_evaluates_its_own():
    """Environment 1 reset (through the C call) with twice the amplitude
    observes its own reference, not the table of the first reset's."""
    venv = make(2, 0.005)
    venv.reset(seed=0)
    eng = venv.unwrapped.engine
    spec = ffi.new("fr_venv_spec *")
    spec[0] = eng.template.spec[0]
    spec.loop.ref.amplitude_rad = 2 * A
    assert lib.fr_venv_reset(eng._v, 1, spec, eng._out_c + 1, ffi.NULL) == 0
    eng.act[:] = 0.0
    for _ in range(10):
        assert lib.fr_venv_step(eng._v, eng._act_c, ffi.NULL, eng._out_c, ffi.NULL) == 0
        out = eng.out
        assert (out["state"] == lib.FR_STATE_ENGAGED).all()
        for i, a in ((0, A), (1, 2 * A)):
            want_q, want_dq = q_d1(out["t"][i], a)
            assert out["qd1"][i] == pytest.approx(float(want_q), rel=0, abs=1e-12)
            assert out["dqd1"][i] == pytest.approx(float(want_dq), rel=0, abs=1e-12)
    venv.close()
