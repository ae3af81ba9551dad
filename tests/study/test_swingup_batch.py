"""Swing-up runs in the C batch (csrc/batch.c, a sweep's points): the catch
clock, falls and re-catches after a push, the let-down, against the single
free-run of the same config (engine/swingup.free_run) and the numpy oracle
(npref_swingup.replay of the free-run's tick inputs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import CONFIGS
from oracle import npref_swingup as ref

from furuta_rt import config, params
from furuta_rt.core import lib
from furuta_rt.engine import experiment, swingup
from furuta_rt.study import sweep_exec

FL_FAST = CONFIGS / "paper" / "fl-fast.yaml"
BASE = [
    "arming.mode=swing_up",
    "plant.counts_per_rev=1000",
    "velocity.cutoff_hz=50",
    "plant.initial_state.q2_rad=3.08",
    "plant.initial_state.q1_rad=0.1",
    "experiment.duration_s=4",
    "experiment.window_s=[1,4]",
]
PUSH = [
    "safety.on_q2_limit=swing_up",
    "plant.push.after_catch_s=1.0",
    "plant.push.tau_nm=0.4",
    "plant.push.duration_s=0.1",
]
#: a corner of the +-15 % box (issue 24's)
CORNER = [0.88, 1.13, 0.9, 1.1, 0.87, 1.14, 1.15, 0.86, 0.9]


def cfg_of(*sets: str, corner: bool = False):
    plant = [
        f"plant.model.theta{i + 1}={config.THETA_PAPER[i] * f!r}" for i, f in enumerate(CORNER)
    ]
    return config.load_config(FL_FAST, [*BASE, *(plant if corner else []), *sets])


CASES = {
    "filtered": ["velocity.method=filtered"],
    "kalman": ["velocity.method=kalman"],
    "push": ["velocity.method=filtered", *PUSH],
    "let_down": ["velocity.method=filtered", "swing_up.let_down=true"],
    "timeout": ["velocity.method=filtered", "swing_up.timeout_s=0.7"],
    "corner_push": ["velocity.method=kalman", *PUSH],
}


def batch_row(cfg, lanes=4):
    rows = sweep_exec.run_batch([(0, cfg), (1, cfg)], lanes=lanes)
    assert rows[0][1] == rows[1][1] or all(
        (isinstance(v, float) and math.isnan(v)) or v == rows[1][1][k]
        for k, v in rows[0][1].items()
    )
    return rows[0][1]


def same(a, b):
    return (a is None and math.isnan(b)) or a == b


@pytest.mark.parametrize("case", sorted(CASES))
def test_batch_swing_up_equals_the_free_run(case):
    """Every swing-up figure, the indexes and the end state of the batch are
    those of `run --free-run` of the same config, bit for bit (the indexes'
    fit lines to 1e-9 relative, as for every batch run)."""
    cfg = cfg_of(*CASES[case], corner=case.startswith("corner"))
    res = experiment.free_run(cfg)
    s = swingup.summary(cfg, res.records)
    row = batch_row(cfg)
    assert row["error"] == ""
    assert row["ticks"] == len(res.records)
    assert row["state"] == res.state
    assert row["swingup.caught"] == s["caught"]
    for k in ("time_to_catch_s", "q1_max_rad", "tau_max_nm", "falls", "catches"):
        assert same(s[k], row[f"swingup.{k}"]), k
    if "let_down_rested" in s:
        assert row["swingup.let_down_rested"] == s["let_down_rested"]
    for k in ("mav_e", "rms_e", "rms_tau", "iae", "ise"):
        a, b = res.indexes[k], row[k]
        assert (math.isnan(a) and math.isnan(b)) or a == b, k
    if case == "timeout":
        assert not s["caught"] and row["state"] == "STOPPED"
    else:
        assert s["caught"]
    if case == "let_down":
        assert s["let_down_rested"] and row["state"] == "COMPLETED"
    if "push" in case:
        # the push's fall and its re-catch, as the records show them
        f = res.records["flags"]
        t0 = cfg.plant.push.after_catch_s - 1e-9  # the push's start
        fell = np.nonzero(((f & lib.FR_RECF_FELL) != 0) & (res.records["t"] >= t0))[0]
        if case != "push" and not len(fell):  # fell before, not caught again by then
            assert math.isnan(row["swingup.push_fell_t_s"])
            return
        assert len(fell) >= 1
        k = int(fell[0])
        assert row["swingup.push_fell_t_s"] == res.records["t"][k]
        if case != "push" and s["catches"] < 2:
            assert math.isnan(row["swingup.recatch_s"])  # not re-caught within duration
            return
        assert s["catches"] >= 2
        kc = k + int(np.nonzero(f[k:] & lib.FR_RECF_CAUGHT)[0][0])
        assert row["swingup.push_fell_t_s"] == res.records["t"][k]
        assert (
            row["swingup.recatch_s"]
            == (int(res.records["tick"][kc]) - int(res.records["tick"][k])) * cfg.loop.period_s
        )
    else:
        assert math.isnan(row["swingup.push_fell_t_s"])


@pytest.mark.parametrize("case", ["filtered", "push"])
def test_batch_swing_up_matches_the_numpy_oracle(case):
    """The catch, the fall and the re-catch ticks of the batch are those the
    numpy mode machine finds on the same tick inputs."""
    cfg = cfg_of(*CASES[case])
    res = experiment.free_run(cfg)
    r = res.records
    armed = r[r["state"] == lib.FR_STATE_ENGAGED]
    g = ref.Gains.from_config(cfg, params.fall_back_q2(cfg) if "push" in case else 0.0)
    want = ref.replay(
        params.theta(cfg),
        cfg.model.beta,
        g,
        np.stack([armed["q1_m"], armed["q2_m"]], 1),
        np.stack([armed["dq1_est"], armed["dq2_est"]], 1),
        cfg.loop.period_s,
    )
    row = batch_row(cfg)
    period = cfg.loop.period_s
    caught = np.nonzero(want.caught)[0]
    assert row["swingup.catches"] == len(caught)
    assert (
        row["swingup.time_to_catch_s"]
        == (int(armed["tick"][caught[0]]) - int(armed["tick"][0])) * period
    )
    assert row["swingup.falls"] == sum(want.fell)
    swing = np.array(want.mode) == "swing_up"
    assert row["swingup.q1_max_rad"] == np.abs(armed["q1_m"][swing]).max()
    if "push" in case:
        kf = int(np.nonzero(want.fell)[0][0])
        kc = int(caught[caught > kf][0])
        assert (
            row["swingup.recatch_s"] == (int(armed["tick"][kc]) - int(armed["tick"][kf])) * period
        )


def test_batch_lanes_do_not_change_a_swing_up_row():
    cfg = cfg_of(*CASES["push"], corner=True)
    a = sweep_exec.run_batch([(0, cfg)], lanes=1)[0][1]
    b = batch_row(cfg, lanes=8)
    assert {k: v for k, v in a.items() if v == v} == {k: v for k, v in b.items() if v == v}


def test_swing_up_torque_after_a_fall_is_the_oracles():
    """After a fall the swing-up starts its energy estimate afresh, the
    learnt bias with it, as the oracle's mode machine does: every swing-up
    tick's commanded torque,
    before the catch and after the fall, is the numpy law's on the same
    tick inputs."""
    cfg = cfg_of(*CASES["corner_push"], corner=True)
    g = ref.Gains.from_config(cfg, params.fall_back_q2(cfg))
    r = experiment.free_run(cfg).records
    armed = r[r["state"] == lib.FR_STATE_ENGAGED]
    want = ref.replay(
        params.theta(cfg),
        cfg.model.beta,
        g,
        np.stack([armed["q1_m"], armed["q2_m"]], 1),
        np.stack([armed["dq1_est"], armed["dq2_est"]], 1),
        cfg.loop.period_s,
    )
    assert sum(want.fell) >= 1
    swing = np.array(want.mode) == "swing_up"
    kf = int(np.nonzero(want.fell)[0][0])
    got, exp = armed["tau_cmd"][swing], np.array(want.tau_cmd)[swing]
    assert np.count_nonzero(swing[kf:]) > 100  # the swing after the fall is compared
    np.testing.assert_allclose(got, exp, rtol=0, atol=1e-9)
