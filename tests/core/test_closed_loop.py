"""The free-run closed loop in C against the numpy loop, and the paper's six
experiments on the simulated rig."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS
from oracle import npref

from furuta_rt import config
from furuta_rt.core import lib
from furuta_rt.engine import experiment, metrics


def cfg_for(kind, omega=1.0, duration=2.0, cpr=0, **extra):
    raw = {
        "controller": {"kind": kind},
        "reference": {"omega_rad_s": omega},
        "plant": {"counts_per_rev": cpr},
        "experiment": {"duration_s": duration, "window_s": [0.5, duration]},
    }
    for k, v in extra.items():
        raw.setdefault(k, {}).update(v)
    return config.validate(raw)


@pytest.mark.parametrize("kind", ["fl", "pid", "ot"])
def test_c_loop_matches_numpy_loop_exact_encoders(kind):
    res = experiment.free_run(cfg_for(kind, omega=2.5, duration=3.0))
    ref = npref.run_closed_loop(kind, duration=3.0, omega=2.5, counts_per_rev=0)
    rec = res.records
    assert len(rec) == len(ref["t"]) == 3001
    for name in ("t", "qd1", "dqd1", "ddqd1"):
        assert np.allclose(rec[name], ref[name], rtol=0, atol=1e-12), name
    for name in ("q1", "q2", "q1_m", "q2_m", "dq1_est", "dq2_est", "tau"):
        assert np.allclose(rec[name], ref[name], rtol=1e-7, atol=1e-8), name
    if kind == "fl":
        assert np.allclose(rec["y"], ref["y"], rtol=1e-7, atol=1e-8)
    else:
        assert np.isnan(rec["y"]).all()


def test_c_loop_matches_numpy_loop_with_quantised_encoders():
    """At 4000 counts/rev a one-count difference is a 1.57 rad/s velocity spike,
    so the runs can only agree until rounding differences reach a count
    boundary; over the first 0.5 s they agree to the count."""
    res = experiment.free_run(
        cfg_for("fl", omega=2.5, duration=0.5, cpr=4000, experiment={"window_s": [0.1, 0.5]})
    )
    ref = npref.run_closed_loop("fl", duration=0.5, omega=2.5, counts_per_rev=4000)
    delta = 2 * np.pi / 4000
    assert np.allclose(res.records["q1_m"], ref["q1_m"], atol=delta / 10)
    assert np.allclose(res.records["q2_m"], ref["q2_m"], atol=delta / 10)
    assert np.allclose(res.records["tau"], ref["tau"], rtol=1e-6, atol=1e-7)


def test_record_layout_and_sampling_conventions():
    res = experiment.free_run(cfg_for("fl", duration=1.0))
    r = res.records
    assert r["tick"].tolist() == list(range(1001))
    assert np.allclose(r["t"], np.arange(1001) * 1e-3, atol=1e-15)
    assert r["q1"][0] == 0.0 and r["q2"][0] == 0.0  # initial state zero
    assert r["dq1_est"][0] == 0.0  # q_{-1} := q_0
    assert r["dqd1"][0] == pytest.approx(1.0)  # de1(0) = omega
    assert (r["state"] == lib.FR_STATE_ENGAGED).all() and (r["trip_cause"] == 0).all()


def test_torque_clamp_is_applied_and_flagged():
    res = experiment.free_run(
        cfg_for(
            "fl",
            omega=2.5,
            duration=1.0,
            cpr=4000,
            safety={"tau_max_nm": 0.3, "q2_limit_rad": 0.7},
            experiment={"window_s": [0.1, 1.0]},
        )
    )
    r = res.records
    assert np.abs(r["tau"]).max() <= 0.3
    clamped = (r["flags"] & 1).astype(bool)
    armed = r["state"] == lib.FR_STATE_ENGAGED
    assert clamped.any()
    assert np.all(np.abs(r["tau_cmd"][clamped]) > 0.3)
    assert np.all(np.abs(r["tau"][clamped]) == 0.3)
    assert np.all(r["tau"][armed & ~clamped] == r["tau_cmd"][armed & ~clamped])
    # clamped this hard, the fast experiment loses the pendulum: the q2 limit
    # trips, and from that tick on the output is zero
    assert res.trip_cause == "q2_limit"
    assert np.all(r["tau"][~armed] == 0.0)


PAPER = sorted((CONFIGS / "paper").glob("*.yaml"))


def test_six_paper_configs_exist():
    names = sorted(p.stem for p in PAPER)
    assert names == sorted(f"{c}-{s}" for c in ("fl", "pid", "ot") for s in ("slow", "fast"))


@pytest.mark.parametrize("path", PAPER, ids=[p.stem for p in PAPER])
def test_paper_experiment_runs_bounded(path):
    cfg = config.load_config(path)
    fast = path.stem.endswith("fast")
    assert cfg.reference.omega_rad_s == (2.5 if fast else 1.0)
    assert cfg.experiment.window_s == ((9.97, 15.0) if fast else (8.71, 15.0))
    assert cfg.plant.counts_per_rev == 4000 and cfg.loop.period_s == 0.001
    res = experiment.free_run(cfg)
    r = res.records
    assert len(r) == 15001
    assert res.state == "COMPLETED" and res.trip_cause == "none"
    assert np.isfinite(r["tau"]).all()
    assert np.abs(r["q2"]).max() < 0.5  # the pendulum stays up
    e1 = r["qd1"] - r["q1"]
    assert np.abs(e1[r["t"] >= 5]).max() < 1.0  # the arm tracks
    # the paper's ranking of the tracking error: pid clearly worst
    s = res.indexes
    assert 0 < s["mav_e"] < (0.8 if fast else 0.2)


def test_paper_ranking_pid_worst():
    mav = {}
    for kind in ("fl", "pid", "ot"):
        cfg = config.load_config(CONFIGS / "paper" / f"{kind}-fast.yaml")
        mav[kind] = experiment.free_run(cfg).indexes["mav_e"]
    assert mav["fl"] < mav["pid"] and mav["ot"] < mav["pid"]
    assert mav["fl"] < mav["ot"]  # as in Table II for omega = 2.5


def test_metric_identities_on_a_paper_run():
    cfg = config.load_config(CONFIGS / "paper" / "fl-slow.yaml")
    res = experiment.free_run(cfg)
    t1, t2 = cfg.experiment.window_s
    s = res.indexes
    assert s["iae"] == pytest.approx(s["mav_e"] * (t2 - t1), rel=1e-12)
    assert s["ise"] == pytest.approx(s["rms_e"] ** 2 * (t2 - t1), rel=1e-12)
    # and against the independent numpy indexes on the same samples
    e1, e2 = metrics.errors(res.records)
    ref = npref.metrics(res.records["t"], e1, e2, res.records["tau"], t1, t2)
    for k in ("mav_e", "rms_e", "rms_tau", "iae", "ise"):
        assert s[k] == pytest.approx(ref[k], rel=1e-10)
    for k in ("iae_fit", "ise_fit"):
        assert s[k]["m"] == pytest.approx(ref[k][0], rel=1e-9)
        assert s[k]["b"] == pytest.approx(ref[k][1], rel=1e-9)
