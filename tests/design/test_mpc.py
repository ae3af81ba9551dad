"""The mpc kind: the C solve against the exact QP solution (scipy's BVLS on
a QP built independently), the same first move as the LQR law where no
bound is active, the bound held on every tick of every run here, the
budget's fall-back counted and flagged, the solve's time and iterations in
the record, the bound's config errors, and no allocation on the tick path
(the probe of tests/c with the MPC)."""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CONFIGS
from oracle import npref_design as ref

from furuta_rt import config, params
from furuta_rt.cli import main
from furuta_rt.controllers import lqr, mpc
from furuta_rt.core import ffi, lib
from furuta_rt.engine import checks, experiment

MPC_FAST = str(CONFIGS / "design" / "mpc-fast.yaml")


def load(sets=()):
    cfg = config.load_config(MPC_FAST, list(sets))
    checks.require_valid(cfg)
    return cfg


def run(cfg):
    """A free-run, with the MPC's bound checked on every tick."""
    r = experiment.free_run(cfg)
    rec = r.records
    tmax = cfg.controller.mpc.tau_max_nm
    assert np.all(np.abs(rec["tau_cmd"]) <= tmax), np.abs(rec["tau_cmd"]).max()
    return r


def solve(cfg, x, ref_in, primed=None):
    lp = params.loop_params(cfg)
    st = ffi.new("fr_ctrl_state *")
    lib.fr_ctrl_reset(ffi.addressof(lp.ctrl), st, cfg.loop.period_s)
    y = ffi.new("double *")
    inp = ffi.new("fr_ctrl_in *", [list(x[:2]), list(x[2:]), *ref_in, 0.0])
    tau = lib.fr_ctrl_step(ffi.addressof(lp.model), ffi.addressof(lp.ctrl), st, inp, y)
    return tau, st, lp


@pytest.mark.parametrize("N, block", [(1, 1), (5, 1), (20, 1), (20, 10), (7, 3)])
def test_first_move_is_the_qps_exact_solution(rng, N, block):
    cfg = load(
        [
            f"controller.mpc.horizon={N}",
            f"controller.mpc.block={block}",
            "controller.mpc.max_iter=100000",
            "controller.mpc.tol_nm=1e-13",
            "controller.mpc.tau_max_nm=0.5",
        ]
    )
    c = mpc.condensed_of(cfg.controller.mpc, lqr.model_of(cfg, params.theta(cfg)))
    d = c.design
    Q, R = np.diag(cfg.controller.mpc.q), np.array([[cfg.controller.mpc.r]])
    # the prediction's own step: the ZOH over block periods (python-control's c2d)
    Ad, Bd = ref.c2d_control(d.lin.A, d.lin.B, block * cfg.loop.period_s)
    active = 0
    for _ in range(25):
        x = np.concatenate([rng.uniform(-0.3, 0.3, 2), rng.uniform(-2, 2, 2)])
        qd1, dqd1, ddqd1 = rng.uniform(-1, 1), rng.uniform(-2, 2), rng.uniform(-5, 5)
        tau, st, lp = solve(cfg, x, (qd1, dqd1, ddqd1))
        assert st.solve.fell_back == 0 and st.solve.iters >= 1
        uff = d.ff[0] * ddqd1 + d.ff[1] * dqd1 + d.ff[2] * np.tanh(100.0 * dqd1)
        e0 = x - np.array([qd1, d.xr[0] * ddqd1, dqd1, d.xr[1] * dqd1])
        v = ref.mpc_first_move(Ad, Bd, block * Q, block * R, N, e0, -0.5 - uff, 0.5 - uff)
        assert tau == pytest.approx(v[0] + uff, abs=1e-6)
        got = np.array([st.mpc.u[i] for i in range(N)])
        assert np.abs(got - (v + uff)).max() < 1e-5
        active += np.any(np.abs(v + uff) >= 0.5 - 1e-9)
        assert abs(tau) <= 0.5
    assert active >= 10  # the bounds were active in most of them


def test_unbounded_first_move_is_the_lqr_law(rng):
    cfg = load(
        [
            "controller.mpc.tau_max_nm=100",
            "controller.mpc.block=1",
            "controller.mpc.tol_nm=1e-12",
            "controller.mpc.max_iter=100000",
            "safety.tau_max_nm=100",
        ]
    )
    for _ in range(10):
        x = np.concatenate([rng.uniform(-0.1, 0.1, 2), rng.uniform(-0.5, 0.5, 2)])
        tau, st, lp = solve(cfg, x, (0.2, 0.5, -1.0))
        inp = ffi.new("fr_ctrl_in *", [list(x[:2]), list(x[2:]), 0.2, 0.5, -1.0, 0.0])
        want = lib.fr_lqr_step(ffi.addressof(lp.model), ffi.addressof(lp.ctrl.mpc.lqr), inp)
        assert tau == pytest.approx(want, abs=1e-8)


def test_fast_trajectory_within_the_bound():
    r = run(load())
    rec = r.records
    assert r.state == "COMPLETED"
    on = rec["state"] == lib.FR_STATE_ENGAGED
    assert (rec["solve_iters"][on] >= 1).all() and (rec["solve_ns"][on] > 0).all()
    assert rec["solve_iters"].max() <= 300 and rec["solve_fallbacks"][-1] == 0
    assert (np.abs(rec["tau_cmd"]) >= 0.5 - 1e-12).any()  # the bound was reached
    s = experiment.summary(r)
    assert s["rms_e"] < 0.2


def test_exhausted_budget_falls_back_and_is_counted():
    cfg = load(["controller.mpc.max_iter=1", "controller.mpc.tol_nm=1e-12"])
    r = run(cfg)
    rec = r.records
    fb = (rec["flags"] & lib.FR_RECF_FALLBACK) != 0
    assert fb.sum() > 0 and rec["solve_fallbacks"][-1] == fb.sum()
    assert (rec["solve_iters"][fb] == 1).all()
    # a fall-back tick's command is the LQR law, clamped to the bound
    lp = params.loop_params(cfg)
    k = np.flatnonzero(fb)[len(np.flatnonzero(fb)) // 2]
    x = rec[k]
    inp = ffi.new(
        "fr_ctrl_in *",
        [
            [x["q1_m"], x["q2_m"]],
            [x["dq1_est"], x["dq2_est"]],
            x["qd1"],
            x["dqd1"],
            x["ddqd1"],
            0.0,
        ],
    )
    want = lib.fr_lqr_step(ffi.addressof(lp.model), ffi.addressof(lp.ctrl.mpc.lqr), inp)
    assert x["tau_cmd"] == pytest.approx(float(np.clip(want, -0.5, 0.5)), abs=1e-12)


def test_balance_from_rest_within_a_tight_bound():
    cfg = load(
        [
            "reference.shape=constant",
            "plant.initial_state.q2_rad=0.1",
            "controller.mpc.tau_max_nm=0.5",
            "experiment.duration_s=4",
            "experiment.window_s=[3, 4]",
        ]
    )
    r = run(cfg)
    assert r.state == "COMPLETED" and np.abs(r.records["q2"][-500:]).max() < 0.05


@pytest.mark.parametrize("counts", [0, 1000])
def test_the_long_horizon_keeps_what_the_clamped_lqg_loses(counts):
    """The fast trajectory at |tau| <= 0.5 N*m: the LQG clamped there trips,
    and so does the MPC with a 20 ms horizon; with 200 ms (20 moves of 10
    periods) the MPC completes it."""
    r = run(load([f"plant.counts_per_rev={counts}"]))
    assert r.state == "COMPLETED" and r.records["solve_fallbacks"][-1] == 0
    lqg = config.load_config(
        str(CONFIGS / "design" / "lqr-fast.yaml"),
        [f"plant.counts_per_rev={counts}", "safety.tau_max_nm=0.5"],
    )
    assert experiment.free_run(lqg).state == "TRIPPED"
    short = run(load([f"plant.counts_per_rev={counts}", "controller.mpc.block=1"]))
    assert short.state == "TRIPPED"


@pytest.mark.parametrize(
    "sets, path, what",
    [
        (["controller.mpc.tau_max_nm=20"], "controller.mpc.tau_max_nm", "<= safety.tau_max_nm"),
        (["controller.mpc.horizon=0"], "controller.mpc.horizon", ">= 1"),
        (["controller.mpc.horizon=51"], "controller.mpc.horizon", "<= 50"),
        (["controller.mpc.q=[1, 2]"], "controller.mpc.q", "4 diagonal values"),
        (["controller.mpc.r=-1"], "controller.mpc.r", "> 0"),
    ],
)
def test_bad_mpc_is_a_config_error(sets, path, what):
    res = CliRunner().invoke(
        main, ["run", "--free-run", "--config", MPC_FAST, *[f"--set={s}" for s in sets]]
    )
    assert res.exit_code == 2 and path in res.output and what in res.output, res.output


def test_tick_allocates_nothing_with_the_mpc(tmp_path):
    from core.test_noalloc import build

    shim, probe = build(tmp_path)
    files = []
    for T in (1e-3, 2e-4):
        cfg = load(
            [
                f"loop.period_s={T}",
                "reference.omega_rad_s=1.0",
                "controller.mpc.tau_max_nm=5",
                "velocity.method=difference",
            ]
        )
        lp = params.loop_params(cfg)
        f = tmp_path / f"ctrl-{T}.bin"
        f.write_bytes(bytes(ffi.buffer(ffi.addressof(lp.ctrl), ffi.sizeof("fr_ctrl_params"))))
        files.append(str(f))
    proc = subprocess.run(
        [str(probe), "mpc", *files],
        env={**os.environ, "LD_PRELOAD": str(shim)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["mpc"] == 1 and out["last_solve_iters"] >= 1
    assert out["control_allocs"] >= 1
    assert out["freerun_ticks"] == 20000 and out["freerun_allocs"] == 0
    assert out["rt_ticks"] >= 10000 and out["rt_allocs"] == 0
    assert out["swing_up_freerun_allocs"] == 0 and out["swing_up_rt_allocs"] == 0


def test_other_kinds_report_no_solve_and_are_not_designed():
    """The record's solve fields are the solving kind's alone (fr_ctrl_solve is
    zeroed before every step), and a design kind not configured is not designed."""
    sets = ["experiment.duration_s=1", "experiment.window_s=[0.5, 1]"]
    cfg = config.load_config(str(CONFIGS / "paper" / "fl-fast.yaml"), sets)
    checks.require_valid(cfg)
    lp = params.loop_params(cfg)
    assert list(lp.ctrl.lqr.K) == [0.0] * 4 and lp.ctrl.mpc.horizon == 0
    rec = experiment.free_run(cfg).records
    assert (rec["solve_ns"] == 0).all() and (rec["solve_iters"] == 0).all()
    assert (rec["solve_fallbacks"] == 0).all()
    assert not (rec["flags"] & lib.FR_RECF_FALLBACK).any()
