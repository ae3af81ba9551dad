"""The lqr kind: K against python-control's dlqr (closed-loop eigenvalues
to 1e-9), the C law against numpy, a runtime set of Q staged as a new K,
bad Q/R and an uncontrollable model as config errors naming the key, the
LQG on the fast trajectory, the swing-up's catch, and the balance recovery
over a +-15 % plant box."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CONFIGS
from oracle import npref_design as ref

from furuta_rt import config, params
from furuta_rt.cli import main
from furuta_rt.controllers import lqr
from furuta_rt.core import ffi, lib
from furuta_rt.engine import checks, experiment
from furuta_rt.runtime import changes

LQR_FAST = str(CONFIGS / "design" / "lqr-fast.yaml")


def design(cfg, name="lqr"):
    """The design of controller.<name> of a validated config."""
    sec = config.controller_section(cfg, name)
    return lqr.design_of(sec, lqr.model_of(cfg, params.theta(cfg)))


def load(sets=()):
    cfg = config.load_config(LQR_FAST, list(sets))
    checks.require_valid(cfg)
    return cfg


@pytest.mark.parametrize(
    "q, r",
    [
        ([20.0, 60.0, 1.0, 1.0], 1.0),
        ([1.0, 1.0, 0.0, 0.0], 0.01),
        ([500.0, 100.0, 5.0, 1.0], 3.0),
        # a full 4x4 (row-major), symmetric positive definite
        ([10, 1, 0, 0, 1, 40, 0.5, 0, 0, 0.5, 2, 0.1, 0, 0, 0.1, 1], 0.5),
    ],
)
def test_poles_match_dlqr(q, r):
    d = design(load([f"controller.lqr.q={json.dumps(q)}", f"controller.lqr.r={r}"]), "lqr")
    Q = np.diag(q) if len(q) == 4 else np.array(q, float).reshape(4, 4)
    K, S, E = ref.dlqr(d.lin.Ad, d.lin.Bd, Q, np.array([[r]]))
    assert np.abs(d.K - K).max() <= 1e-9 * max(1.0, np.abs(K).max())
    mine = np.sort_complex(np.linalg.eigvals(d.lin.Ad - d.lin.Bd @ d.K))
    assert np.abs(mine - np.sort_complex(E)).max() < 1e-9
    assert np.abs(d.P - S).max() <= 1e-9 * np.abs(S).max()


def test_c_law_matches_numpy(rng):
    cfg = load()
    lp = params.loop_params(cfg)
    d = design(cfg, "lqr")
    st = ffi.new("fr_ctrl_state *")
    y = ffi.new("double *")
    assert lp.ctrl.kind == lib.FR_CTRL_LQR and lib.fr_ctrl_check(ffi.addressof(lp.ctrl)) == 0
    beta = cfg.model.beta
    for _ in range(200):
        q, dq = rng.uniform(-0.5, 0.5, 2), rng.uniform(-3, 3, 2)
        qd1, dqd1, ddqd1 = rng.uniform(-1, 1), rng.uniform(-2.5, 2.5), rng.uniform(-6, 6)
        inp = ffi.new("fr_ctrl_in *", [list(q), list(dq), qd1, dqd1, ddqd1, 0.0])
        got = lib.fr_ctrl_step(ffi.addressof(lp.model), ffi.addressof(lp.ctrl), st, inp, y)
        xr = np.array([qd1, d.xr[0] * ddqd1, dqd1, d.xr[1] * dqd1])
        x = np.array([q[0], q[1], dq[0], dq[1]])
        ff = d.ff[0] * ddqd1 + d.ff[1] * dqd1 + d.ff[2] * np.tanh(beta * dqd1)
        want = float(-(d.K @ (x - xr))[0] + ff)
        assert got == pytest.approx(want, rel=1e-13, abs=1e-13)
        assert math.isnan(y[0])


def test_sine_feedforward_is_the_linear_plants_motion():
    """Along x_ref(t) with u_ff the linearised plant's derivative is x_ref's
    own (theta7 neglected): the feedforward asks for a motion the plant has."""
    cfg = load(["model.theta7=1e-12"])
    d = design(cfg, "lqr")
    A, B = d.lin.A, d.lin.B
    w = cfg.reference.omega_rad_s
    for t in np.linspace(0, 2.5, 11):
        qd, dqd, ddqd, dddqd = (
            np.sin(w * t),
            w * np.cos(w * t),
            -w * w * np.sin(w * t),
            -(w**3) * np.cos(w * t),
        )
        xr = np.array([qd, d.xr[0] * ddqd, dqd, d.xr[1] * dqd])
        dxr = np.array([dqd, d.xr[0] * dddqd, ddqd, d.xr[1] * ddqd])
        u = d.ff[0] * ddqd + d.ff[1] * dqd  # the linear part (no Coulomb term)
        assert np.abs(A @ xr + B[:, 0] * u - dxr).max() < 1e-9


def test_runtime_set_of_q_stages_a_new_k():
    cfg = load()
    new, changed, old = changes.prepare(cfg, ["controller.lqr.q=[50, 80, 2, 1]"], engaged=True)
    assert changed == {"controller.lqr.q": [50.0, 80.0, 2.0, 1.0]}
    lp_old, lp_new = params.loop_params(cfg), params.loop_params(new)
    d = design(new, "lqr")
    K, _, _ = ref.dlqr(d.lin.Ad, d.lin.Bd, np.diag([50.0, 80.0, 2.0, 1.0]), np.array([[1.0]]))
    assert np.abs(np.array(list(lp_new.ctrl.lqr.K)) - K[0]).max() < 1e-9 * np.abs(K).max()
    assert list(lp_new.ctrl.lqr.K) != list(lp_old.ctrl.lqr.K)
    # staged into a running loop, taken at one tick boundary
    loop = experiment.build_loop(config.replace(cfg, {"safety.heartbeat_timeout_s": 0.0}))
    loop.arm()
    loop.run(10)
    loop.stage(lp_new)
    recs, _ = loop.run(2)
    assert recs["flags"][0] & lib.FR_RECF_PARAMS and not loop.pending
    with pytest.raises(checks.ConfigErrors, match="controller.lqr.q"):
        changes.prepare(cfg, ["controller.lqr.q=[1, 2, 3]"], engaged=True)


@pytest.mark.parametrize(
    "sets, path, what",
    [
        (["controller.lqr.q=[1, 2, 3]"], "controller.lqr.q", "4 diagonal values or 16"),
        (["controller.lqr.q=[1, -2, 1, 1]"], "controller.lqr.q", "positive semi-definite"),
        (
            ["controller.lqr.q=[1,2,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]"],
            "controller.lqr.q",
            "symmetric",
        ),
        (["controller.lqr.q=[0, 1, 1, 1]"], "controller.lqr.q", "unstable mode"),  # the arm unseen
        (["controller.lqr.q=[1, .nan, 1, 1]"], "controller.lqr.q", "finite"),
        (["controller.lqr.r=0"], "controller.lqr.r", "> 0"),
        (["controller.lqr.r=.inf"], "controller.lqr.r", "finite"),
        # theta3 = 0 decouples the pendulum from the arm: the torque cannot move it
        (["model.theta3=1e-300", "model.theta4=1e-301"], "model", "stabilisable"),
    ],
)
def test_bad_design_is_a_config_error(sets, path, what):
    res = CliRunner().invoke(main, ["check", "--config", LQR_FAST, *[f"--set={s}" for s in sets]])
    assert res.exit_code != 0
    assert path in res.output and what in res.output, res.output
    # and before any torque: run refuses it as a usage error
    run = CliRunner().invoke(
        main, ["run", "--free-run", "--config", LQR_FAST, *[f"--set={s}" for s in sets]]
    )
    assert run.exit_code == 2 and path in run.output and "Traceback" not in run.output


def test_lqg_tracks_the_fast_trajectory():
    r = experiment.free_run(load())  # velocity.method kalman, 4000 counts/rev
    s = experiment.summary(r)
    assert s["state"] == "COMPLETED"
    assert s["rms_e"] < 0.2 and s["rms_tau"] < 0.5  # tau_fl: 0.31 rad at 0.85 N*m here


def test_catches_after_the_swing_up():
    cfg = load(
        [
            "arming.mode=swing_up",
            f"plant.initial_state.q2_rad={math.pi - 0.05}",
            "plant.counts_per_rev=1000",
            "experiment.duration_s=20",
            "experiment.window_s=[15, 20]",
        ]
    )
    r = experiment.free_run(cfg)
    rec = r.records
    assert r.state == "COMPLETED", r.state
    caught = np.flatnonzero(rec["flags"] & lib.FR_RECF_CAUGHT)
    assert caught.size >= 1
    after = rec[caught[-1] + 3000 :]
    assert np.abs(after["q2"]).max() < 0.3 and not (after["flags"] & lib.FR_RECF_SWINGUP).any()


def recovery_cfg(th_factors, q2_0):
    sets = [
        "reference.shape=constant",
        "reference.offset_rad=0",
        "experiment.duration_s=4",
        "experiment.window_s=[3, 4]",
        f"plant.initial_state.q2_rad={q2_0!r}",
        "arming.catch_q2_rad=0.3",
        "safety.q2_limit_rad=0.7",
    ]
    nominal = config.model_theta(load())
    for i, f in enumerate(th_factors):
        sets.append(f"plant.model.theta{i + 1}={nominal[i] * float(f)!r}")
    return load(sets)


def test_balance_recovers_on_the_plant_box():
    """From |q2| = 0.25 rad at rest, within the paper configs' 10 N*m, on a
    +-15 % box of every theta of the plant (seeded: the same 40 plants every
    run, 8 of them corners): balanced at the end on >= 95 %: no trip, and over
    the last 0.5 s |q2| < 0.1 rad and |q1| < 0.3 rad (the design leaves out the
    Coulomb friction, whose stick-slip leaves a small limit cycle)."""
    rng = np.random.default_rng(23)
    boxes = [rng.choice([0.85, 1.15], 9) for _ in range(8)]
    boxes += [rng.uniform(0.85, 1.15, 9) for _ in range(32)]
    ok = 0
    for k, f in enumerate(boxes):
        cfg = recovery_cfg(f, 0.25 if k % 2 else -0.25)
        r = experiment.free_run(cfg)
        end = r.records[-500:]
        assert np.abs(r.records["tau"]).max() <= 10.0
        ok += (
            r.state == "COMPLETED"
            and np.abs(end["q2"]).max() < 0.1
            and np.abs(end["q1"]).max() < 0.3
        )
    assert ok >= 0.95 * len(boxes), ok


def test_design_lqr_cli(tmp_path):
    js, out = tmp_path / "d.json", tmp_path / "gains.yaml"
    res = CliRunner().invoke(
        main,
        [
            "design",
            "lqr",
            "--config",
            LQR_FAST,
            "--q",
            "[50, 80, 2, 1]",
            "--r",
            "0.5",
            "--json",
            str(js),
            "--out",
            str(out),
            "--set",
            "experiment.duration_s=10",
            "--set",
            "experiment.window_s=[5, 10]",
        ],
    )
    assert res.exit_code == 0, res.output
    assert "poles" in res.output and "margins" in res.output and "rms tau" in res.output
    d = json.loads(js.read_text())
    lz = design(load(), "lqr").lin
    K, _, E = ref.dlqr(lz.Ad, lz.Bd, np.diag([50.0, 80.0, 2.0, 1.0]), np.array([[0.5]]))
    assert np.abs(np.array(d["K"]) - K[0]).max() < 1e-9 * np.abs(K).max()
    poles = np.sort_complex(np.array([complex(a, b) for a, b in d["poles"]]))
    assert np.abs(poles - np.sort_complex(E)).max() < 1e-9
    assert d["expected"]["state"] == "COMPLETED" and d["expected"]["rms_tau_nm"] > 0
    assert (
        0 < d["margins"]["return_difference_min"] <= 1.0 + 1e-9
    )  # LQR: |1 + L| >= 1 in continuous time
    # the fragment, laid over the config, is the same design
    frag = config.load_config(LQR_FAST, [])
    import yaml

    sec = yaml.safe_load(out.read_text())["controller"]["lqr"]
    cfg = load([f"controller.lqr.q={json.dumps(sec['q'])}", f"controller.lqr.r={sec['r']}"])
    assert np.abs(design(cfg, "lqr").K - K).max() < 1e-9 * np.abs(K).max()
    assert frag.controller.kind == "lqr"
    bad = CliRunner().invoke(main, ["design", "lqr", "--config", LQR_FAST, "--q", "[1, 2]"])
    assert bad.exit_code == 2 and "controller.lqr.q" in bad.output
