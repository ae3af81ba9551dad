"""The Kalman velocity estimate (velocity.method: kalman, issue 12) against
the independent numpy oracle (tests/npref_kalman.py): its gain, every step
of a whole run, late ticks, runtime changes, the encoder resolution from the
configured backend, config errors, and the closed-loop acceptance bounds on
the simulated rig at 1000 and 4000 counts/rev."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import CONFIGS, ROOT, cli_env
from oracle import npref_kalman as nk

from furuta_rt import config, kalman, params
from furuta_rt.core import Loop, ffi, lib
from furuta_rt.engine import experiment
from furuta_rt.hw import plant
from furuta_rt.hw.sim import SimBackend

PERIOD_NS = 1_000_000
PAPER = CONFIGS / "paper"


def paper_cfg(name: str, *sets: str) -> dict:
    raw = config.load_config(PAPER / f"{name}.yaml").to_dict()
    for s in sets:
        config.apply_override(raw, s)
    return config.validate(raw)


def kalman_sets(cpr: int, model: str = "plant", position: str = "measured") -> tuple:
    return (
        f"plant.counts_per_rev={cpr}",
        "velocity.method=kalman",
        f"velocity.kalman.model={model}",
        f"velocity.kalman.position={position}",
    )


def close_per_step(c: np.ndarray, ref: np.ndarray, tol: float = 1e-12) -> float:
    """max |c - ref| / max(|ref|, 1): relative, with 1 rad/s (rad) as the
    scale near zero crossings.  Returns it for the assertion message."""
    err = np.abs(c - ref) / np.maximum(np.abs(ref), 1.0)
    return float(np.max(err))


# ---- the gain ---------------------------------------------------------------


@pytest.mark.parametrize("order,a", [(3, 0.0), (2, 0.0), (2, "pendulum")])
@pytest.mark.parametrize("cpr", [1000, 4000, 0])
@pytest.mark.parametrize("q", [1e-6, 1e-4, 1.0, 1e2, 1e4, 1e6])
def test_gain_solves_the_riccati_equation_as_the_oracle_does(order, a, cpr, q):
    """The package doubles (SDA); the oracle iterates the Riccati recursion.
    The plant model's pendulum gain is designed with its gravity stiffness."""
    if a == "pendulum":
        a = float(nk.stiffness()[1])
        cfg = config.validate({})
        assert kalman.plant_stiffness(cfg)[1] == pytest.approx(a, rel=1e-12)
    d = 2 * math.pi / cpr if cpr else 0.0
    K, P = kalman.steady_state_gain(1e-3, q, kalman.measurement_variance(d), order, a)
    ref = nk.gain(1e-3, q, cpr, order, a)
    assert np.allclose(K, ref, rtol=1e-10, atol=0), (K, ref)
    assert (
        nk.dare_residual(nk.f_matrix(1e-3, order, a), nk.q_matrix(1e-3, q, order), nk.r_of(cpr), P)
        < 1e-12
    )


def test_gain_at_the_schema_bounds_converges():
    for order, q in ((3, 1e-6), (3, 1e12), (2, 1e-9), (2, 1e12)):
        for d in (2 * math.pi / 1000, 0.0):
            K, _ = kalman.steady_state_gain(1e-3, q, kalman.measurement_variance(d), order)
            assert all(math.isfinite(k) for k in K) and 0 < K[0] <= 1


def test_the_counts_per_rev_of_the_configured_backend_set_the_measurement_noise():
    """Sim: plant.counts_per_rev for both joints; s626: backend.s626.counts_per_rev
    per joint (the plant's value then does not apply)."""
    sim = config.validate(
        {
            "plant": {"counts_per_rev": 1000},
            "velocity": {"method": "kalman", "kalman": {"model": "acceleration"}},
        }
    )
    K = kalman.gains(sim)
    q = sim.velocity.kalman.process_noise
    assert np.allclose(K[0], nk.gain(1e-3, q[0], 1000), rtol=1e-10)
    assert np.allclose(K[1], nk.gain(1e-3, q[1], 1000), rtol=1e-10)
    raw = config.load_config(CONFIGS / "rig" / "s626-simulated.yaml").to_dict()
    config.apply_override(raw, "backend.s626.counts_per_rev=[1000, 4000]")
    config.apply_override(raw, "plant.counts_per_rev=0")
    config.apply_override(raw, "velocity.method=kalman")
    rig = config.validate(raw)
    qp = rig.velocity.kalman.plant_process_noise
    order = 2 if rig.velocity.kalman.model == "plant" else 3
    qn = qp if order == 2 else rig.velocity.kalman.process_noise
    lp = params.loop_params(rig)
    got = [[lp.vel.kalman_gain[j][i] for i in range(3)] for j in range(2)]
    a = nk.stiffness() if order == 2 else np.zeros(2)
    assert np.allclose(got[0], nk.gain(1e-3, qn[0], 1000, order, a[0]), rtol=1e-10)
    assert np.allclose(got[1], nk.gain(1e-3, qn[1], 4000, order, a[1]), rtol=1e-10)
    assert lp.vel.method == lib.FR_VEL_KALMAN


# ---- the C estimator equals the oracle's, step by step ----------------------


@pytest.mark.parametrize(
    "model,position,cpr",
    [
        ("plant", "measured", 1000),
        ("plant", "filtered", 4000),
        ("acceleration", "measured", 1000),
        ("acceleration", "filtered", 4000),
    ],
)
def test_c_estimator_equals_the_oracle_at_every_step_of_a_whole_run(model, position, cpr):
    """fl-fast, 15 s: the records' measured positions and torques replayed
    through the oracle give the C loop's estimates to 1e-12 at every step."""
    cfg = paper_cfg("fl-fast", *kalman_sets(cpr, model, position))
    res = experiment.free_run(cfg)
    rec = res.records
    assert len(rec) == 15001 and res.trip_cause == "none"
    dq, _ = nk.replay(rec, 1e-3, kalman.gains(cfg), model)
    for j, name in enumerate(("dq1_est", "dq2_est")):
        err = close_per_step(rec[name], dq[:, j])
        assert err <= 1e-12, (name, err)


def test_the_filtered_position_is_what_the_controller_uses():
    """position: filtered gives tau_fl of the oracle's filtered position and
    velocity; measured gives it of the measured position (checked on
    tau = tau_fl(q, dq_est, reference) of the records)."""
    from oracle import npref

    for position in ("filtered", "measured"):
        cfg = paper_cfg(
            "fl-fast",
            *kalman_sets(1000, "plant", position),
            "experiment.duration_s=2.0",
            "experiment.window_s=[1.0, 2.0]",
        )
        rec = experiment.free_run(cfg).records
        dq, qf = nk.replay(rec, 1e-3, kalman.gains(cfg), "plant")
        qm = np.stack([rec["q1_m"], rec["q2_m"]], axis=1)
        qc = qf if position == "filtered" else qm
        g = npref.PAPER_GAINS["fl"]
        for k in range(100, 2000, 97):
            tau, _ = npref.tau_fl(
                npref.THETA_PAPER,
                npref.BETA,
                qc[k],
                dq[k],
                rec["qd1"][k],
                rec["dqd1"][k],
                rec["ddqd1"][k],
                g["kp"],
                g["delta1"],
                g["delta2"],
            )
            assert tau == pytest.approx(rec["tau_cmd"][k], rel=1e-9, abs=1e-12), (position, k)
        assert np.max(np.abs(qf - qm)) > 1e-4  # the filtered position is not the reading


@pytest.mark.parametrize("model", ["acceleration", "plant"])
def test_a_late_tick_predicts_over_the_periods_that_passed(model):
    """The stepped clock wakes ticks 1.5 to 4.2 periods late: each predicts with
    F(nT) over the n periods that passed and corrects once with the
    steady-state gain, exactly as the oracle does (n from the record ticks)."""
    cfg = paper_cfg(
        "fl-fast",
        *kalman_sets(1000, model),
        "safety.max_consecutive_overruns=0",
        "safety.heartbeat_timeout_s=0",
    )
    be = SimBackend(plant.plant_params(cfg), 1e-3)
    loop = Loop(params.loop_params(cfg), params.safety_params(cfg), be)
    loop.arm()
    late = [0] * 3000
    for i, f in ((500, 1.5), (900, 2.0), (1400, 4.2), (1401, 1.0), (2200, 3.7)):
        late[i] = int(f * PERIOD_NS)
    rec = loop.stepped(3000, wake_late_ns=late)
    steps = np.diff(rec["tick"])
    assert sorted(set(steps.tolist())) == [1, 2, 3, 4, 5]
    dq, _ = nk.replay(rec, 1e-3, kalman.gains(cfg), model)
    for j, name in enumerate(("dq1_est", "dq2_est")):
        assert close_per_step(rec[name], dq[:, j]) <= 1e-12, name
    # and it is a prediction: one correction with the gain of one period
    # from the estimate before, over n periods (checked on the 4-period gap)
    k = int(np.flatnonzero(steps == 5)[0]) + 1
    est = nk.KalmanRef(1e-3, kalman.gains(cfg), model)
    for i in range(k):
        est.step(
            [rec["q1_m"][i], rec["q2_m"][i]],
            int(steps[i - 1]) if i else 1,
            float(rec["tau"][i - 1]) if i else 0.0,
        )
    assert est.x is not None
    x = est.x.copy()
    h = 5e-3
    acc = x[:, 2] if model == "acceleration" else None
    if acc is None:
        from oracle import npref

        t_held = float(rec["tau"][k - 1])
        acc = (
            npref.fz(npref.THETA_PAPER, npref.BETA, x[:, 0], x[:, 1])
            + npref.gz(npref.THETA_PAPER, x[:, 0]) * t_held
        )
    qp = x[0, 0] + h * x[0, 1] + h * h / 2 * acc[0]
    vp = x[0, 1] + h * acc[0]
    K = kalman.gains(cfg)[0]
    assert rec["dq1_est"][k] == pytest.approx(vp + K[1] * (rec["q1_m"][k] - qp), rel=1e-12)


def test_runtime_change_of_method_and_noise_at_a_tick_boundary():
    """difference -> kalman starts from the last reading and estimate; a noise
    change keeps the state and takes the new gain; both flagged ticks."""
    cfg = paper_cfg(
        "fl-fast",
        "plant.counts_per_rev=1000",
        "safety.heartbeat_timeout_s=0",
        "velocity.kalman.model=acceleration",
    )
    be = SimBackend(plant.plant_params(cfg), 1e-3)
    loop = Loop(params.loop_params(cfg), params.safety_params(cfg), be)
    loop.arm()
    before = loop.stepped(2000)
    raw = config.load_config(PAPER / "fl-fast.yaml").to_dict()
    for s in (
        "plant.counts_per_rev=1000",
        "safety.heartbeat_timeout_s=0",
        "velocity.method=kalman",
        "velocity.kalman.model=acceleration",
    ):
        config.apply_override(raw, s)
    cfg2 = config.validate(raw)
    loop.stage(params.loop_params(cfg2))
    mid = loop.stepped(1000)
    assert mid["flags"][0] & lib.FR_RECF_PARAMS
    config.apply_override(raw, "velocity.kalman.process_noise=[300, 3000]")
    cfg3 = config.validate(raw)
    loop.stage(params.loop_params(cfg3))
    after = loop.stepped(1000)
    assert after["flags"][0] & lib.FR_RECF_PARAMS
    config.apply_override(raw, "velocity.kalman.model=plant")
    cfg4 = config.validate(raw)
    loop.stage(params.loop_params(cfg4))
    recs_p = loop.stepped(1000)
    assert recs_p["flags"][0] & lib.FR_RECF_PARAMS
    # the oracle: seeded with the last reading and the difference's estimate
    K2, K3, K4 = kalman.gains(cfg2), kalman.gains(cfg3), kalman.gains(cfg4)
    est = nk.KalmanRef(1e-3, K2, "acceleration")
    est.x = np.array(
        [
            [before["q1_m"][-1], before["dq1_est"][-1], 0.0],
            [before["q2_m"][-1], before["dq2_est"][-1], 0.0],
        ]
    )
    out = []
    for i in range(1000):
        out.append(est.step([mid["q1_m"][i], mid["q2_m"][i]])[0])
    est.K = np.array(K3)
    for i in range(1000):
        out.append(est.step([after["q1_m"][i], after["q2_m"][i]])[0])
    # to the plant model: the state kept, the first prediction without an
    # acceleration, then f_z + g_z tau with the torque of the tick before
    est.K, est.model = np.array(K4), "plant"
    for i in range(1000):
        t_held = float(recs_p["tau"][i - 1]) if i else float(after["tau"][-1])
        out.append(
            est.step(
                [recs_p["q1_m"][i], recs_p["q2_m"][i]], 1, t_held, u=[0.0, 0.0] if i == 0 else None
            )[0]
        )
    dq = np.array(out)
    for j, name in enumerate(("dq1_est", "dq2_est")):
        c = np.concatenate([mid[name], after[name], recs_p[name]])
        assert close_per_step(c, dq[:, j]) <= 1e-12, name
    assert (
        np.concatenate([mid["state"], after["state"], recs_p["state"]]) == lib.FR_STATE_ENGAGED
    ).all()


def test_runtime_set_through_the_supervisor():
    import time

    from furuta_rt.runtime.supervisor import State, Supervisor

    raw = {
        "loop": {"require_realtime": False, "ring_capacity": 16384},
        # the pendulum hanging under the arm PD: the loop thread here is not
        # SCHED_FIFO and may run tens of ms late (numpy's threads designing
        # the Kalman gain beside it), which let an upright pendulum fall
        # (q2_limit) in about one run in six; what is tested is the staged set
        "controller": {"kind": "armpd"},
        "plant": {"counts_per_rev": 1000, "initial_state": {"q2_rad": 3.14159}},
        "safety": {"max_consecutive_overruns": 0, "heartbeat_timeout_s": 0.3},
        "arming": {"catch_hold_s": 0.05},
    }
    sup = Supervisor(config.validate(raw), keep_records=True)
    sup.start()
    try:
        sup.arm()
        end = time.monotonic() + 3.0
        while sup.state != State.ENGAGED and time.monotonic() < end:
            sup.cycle()
            time.sleep(0.01)
        assert sup.state == State.ENGAGED
        got = sup.set(
            ["velocity.method=kalman", "velocity.kalman.plant_process_noise=[1.0e-3, 1.0e-3]"]
        )
        assert got == {
            "velocity.method": "kalman",
            "velocity.kalman.plant_process_noise": [1e-3, 1e-3],
        }
        for _ in range(30):
            sup.cycle()
            time.sleep(0.01)
        assert sup.cfg.velocity.method == "kalman"
        assert any(e["event"] == "set" for e in sup.events)
        with pytest.raises(config.ConfigError, match="velocity.kalman.process_noise"):
            sup.set(["velocity.kalman.process_noise=[-1, 1]"])  # never staged
        assert sup.set(["velocity.method=difference"]) == {"velocity.method": "difference"}
        for _ in range(30):
            sup.cycle()
            time.sleep(0.01)
        r = sup.records()
        flagged = np.flatnonzero(r["flags"] & lib.FR_RECF_PARAMS)
        assert len(flagged) == 2 and sup.state == State.ENGAGED
        # with the Kalman filter between the two sets the estimate is smooth:
        # no 6.3 rad/s steps of the backward difference at 1000 counts/rev
        k0, k1 = flagged
        steps = np.abs(np.diff(r["dq1_est"][k0 + 50 : k1]))
        assert len(steps) > 100 and steps.max() < 0.5
        after = np.abs(np.diff(r["dq1_est"][k1 + 1 :]))
        assert after.max() > 3.0  # eq. (60) again
    finally:
        sup.stop()


# ---- config errors ----------------------------------------------------------


@pytest.mark.parametrize(
    "assignment,key",
    [
        ("velocity.kalman.process_noise=[-1, 100]", "velocity.kalman.process_noise"),
        ("velocity.kalman.process_noise=[.nan, 100]", "velocity.kalman.process_noise"),
        ("velocity.kalman.plant_process_noise=[0, 1]", "velocity.kalman.plant_process_noise"),
        ("velocity.kalman.plant_process_noise=[1, .inf]", "velocity.kalman.plant_process_noise"),
        ("velocity.method=kalmann", "velocity.method"),
        ("velocity.kalman.model=constant", "velocity.kalman.model"),
        ("velocity.kalman.position=raw", "velocity.kalman.position"),
    ],
)
def test_bad_values_are_config_errors_naming_the_key(assignment, key, tmp_path):
    raw: dict = {}
    config.apply_override(raw, assignment)
    with pytest.raises(config.ConfigError) as e:
        config.validate(raw)
    assert e.value.path == key
    # and on the command line: exit 2, the key in the message, no traceback
    cfg = tmp_path / "c.yaml"
    cfg.write_text("{}\n")
    p = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "check", "--config", str(cfg), "--set", assignment],
        capture_output=True,
        text=True,
        env=cli_env(),
        cwd=ROOT,
    )
    assert p.returncode == 2, p.stdout + p.stderr
    assert key in p.stdout + p.stderr and "Traceback" not in p.stderr


def test_the_c_core_refuses_a_gain_that_is_no_steady_state_gain():
    vp = ffi.new("fr_vel_params *")
    vp.method = lib.FR_VEL_KALMAN
    s = ffi.new("fr_vel_state *")
    vp.kalman_gain = [[0.2, 20.0, 1000.0], [0.2, 20.0, 1000.0]]
    assert lib.fr_vel_init(s, vp, 1e-3) == lib.FR_OK
    for bad in ([0.0, 1.0, 1.0], [1.5, 1.0, 1.0], [0.2, -1.0, 1.0], [0.2, 1.0, math.nan]):
        vp.kalman_gain = [bad, [0.2, 20.0, 1000.0]]
        assert lib.fr_vel_init(s, vp, 1e-3) == lib.FR_EINVAL, bad
    vp.kalman_gain = [[0.2, 20.0, 1000.0], [0.2, 20.0, 1000.0]]
    vp.kalman_model = lib.FR_KMODEL_PLANT  # the plant model estimates no acceleration
    assert lib.fr_vel_init(s, vp, 1e-3) == lib.FR_EINVAL
    vp.kalman_model = 7
    assert lib.fr_vel_init(s, vp, 1e-3) == lib.FR_EINVAL


# ---- acceptance on the simulated rig -----------------------------------------

EXPERIMENTS = [f"{k}-{s}" for k in ("fl", "pid", "ot") for s in ("fast", "slow")]


@pytest.fixture(scope="module")
def exact_runs() -> dict:
    return {
        n: experiment.free_run(paper_cfg(n, "plant.counts_per_rev=0")).indexes for n in EXPERIMENTS
    }


#: relative changes of the process noise too small to matter to anyone: at
#: 1000 counts/rev each one moves some rounding across a count boundary, and
#: the slow runs' MAV{e} (a mean of |e1| + |e2|, the pendulum dithering within
#: a count) scatters by a few per cent from one to the next
PERTURB = (1.0, 1 + 1e-6, 1 - 1e-6, 1 + 1e-5, 1 - 1e-5, 1 + 1e-4, 1 - 1e-4)


@pytest.mark.parametrize("cpr", [1000, 4000])
@pytest.mark.parametrize("name", EXPERIMENTS)
def test_kalman_at_coarse_encoders_is_near_exact_sensing(name, cpr, exact_runs):
    """The default estimator (the plant model, 1.0e-4 rad²/s³) and six
    equivalent ones (the noise changed by 1e-6 to 1e-4 relative): every run
    within RMS{tau} <= 1.10x of the exact-sensing run; MAV{e} no worse than
    2 % above it in the median of the seven (the issue's bound), and every
    run no worse than 2 % above it except the slow trajectories at 1000
    counts/rev, whose single runs scatter (within 5 %; docs/velocity.md).

    The requirement is one-sided ("no worse than"), and so is the bound:
    pid-slow at 1000 counts/rev tracks about 2 % *better* than exact
    sensing (median 0.977 on an AMD EPYC VM, 0.986 on a Xeon), which meets
    it."""
    ex = exact_runs[name]
    q0 = config.validate({}).velocity.kalman.plant_process_noise[0]
    mav, tau = [], []
    for f in PERTURB:
        q = q0 * f
        res = experiment.free_run(
            paper_cfg(
                name, *kalman_sets(cpr), f"velocity.kalman.plant_process_noise=[{q!r}, {q!r}]"
            )
        )
        assert res.trip_cause == "none"
        mav.append(res.indexes["mav_e"] / ex["mav_e"])
        tau.append(res.indexes["rms_tau"] / ex["rms_tau"])
    assert max(tau) <= 1.10, tau
    scatter = 0.05 if (cpr == 1000 and name.endswith("slow")) else 0.02
    assert mav_no_worse(max(mav), scatter), mav
    assert mav_no_worse(float(np.median(mav)), 0.02), mav


def mav_no_worse(ratio: float, by: float) -> bool:
    """MAV{e} (as a ratio to exact sensing) no worse than ``by`` above it:
    a lower MAV{e} (better tracking) meets the bound at any distance."""
    return ratio <= 1 + by


def test_the_mav_bound_is_one_sided():
    assert mav_no_worse(0.977, 0.02) and mav_no_worse(0.5, 0.02)  # better: met
    assert mav_no_worse(1.02, 0.02) and not mav_no_worse(1.021, 0.02)


@pytest.mark.parametrize("cpr", [1000, 4000])
def test_constant_acceleration_model_on_the_fast_trajectories(cpr, exact_runs):
    """The model-free variant at its default noise meets the same bounds on
    the fast trajectories (docs/velocity.md gives the slow ones)."""
    for name in ("fl-fast", "pid-fast", "ot-fast"):
        ex = exact_runs[name]
        ix = experiment.free_run(paper_cfg(name, *kalman_sets(cpr, "acceleration"))).indexes
        assert ix["rms_tau"] <= 1.10 * ex["rms_tau"], (name, ix["rms_tau"], ex["rms_tau"])
        assert mav_no_worse(ix["mav_e"] / ex["mav_e"], 0.02), (name, ix["mav_e"], ex["mav_e"])


def test_the_oracle_closed_loop_agrees_with_the_c_loop_fl_fast_1000():
    """The numpy closed loop with the oracle's Kalman (its own gain, plant,
    quantiser and tau_fl) gives the same indexes as the C loop, and meets
    the bounds against its own exact-sensing run (npref)."""
    from oracle import npref

    cfg = paper_cfg("fl-fast", *kalman_sets(1000))
    c = experiment.free_run(cfg).indexes
    q = tuple(cfg.velocity.kalman.plant_process_noise)
    ref = nk.run_closed_loop_kalman("fl", omega=2.5, counts_per_rev=1000, q=q)
    ix = npref.closed_loop_metrics(ref, 9.97, 15.0)
    exact = npref.closed_loop_metrics(
        npref.run_closed_loop("fl", omega=2.5, counts_per_rev=0, tau_max=10.0), 9.97, 15.0
    )
    for key in ("mav_e", "rms_tau"):
        assert ix[key] == pytest.approx(c[key], rel=0.01), key
    assert ix["rms_tau"] <= 1.10 * exact["rms_tau"]
    assert mav_no_worse(ix["mav_e"] / exact["mav_e"], 0.02)


def test_through_the_simulated_board_the_experiment_agrees_with_the_sim_backend():
    """configs/rig/s626-simulated.yaml (fl-fast at 1000 counts/rev, the Kalman
    filter by default) on its ticks clock, against the same experiment on the
    sim backend: within 5 %."""
    raw = config.load_config(CONFIGS / "rig" / "s626-simulated.yaml").to_dict()
    config.apply_override(raw, "backend.simulated.time_base=ticks")
    board = config.validate(raw)
    assert board.velocity.method == "kalman"
    rb = experiment.free_run(board)
    config.apply_override(raw, "backend.kind=sim")
    config.apply_override(raw, "plant.counts_per_rev=1000")
    sim = config.validate(raw)
    rs = experiment.free_run(sim)
    assert rb.trip_cause == "none" and rs.trip_cause == "none"
    for key in ("mav_e", "rms_tau"):
        assert rb.indexes[key] == pytest.approx(rs.indexes[key], rel=0.05), key
    ex = experiment.free_run(paper_cfg("fl-fast", "plant.counts_per_rev=0")).indexes
    assert rb.indexes["rms_tau"] <= 1.10 * ex["rms_tau"]


# ---- offline comparison and the report -----------------------------------------


def test_velocity_compare_replays_a_logged_run(tmp_path):
    """`furuta-rt velocity compare` on the npz of a run at 1000 counts/rev:
    the replay of the run's own method reproduces its records exactly; the
    lags against the zero-phase reference are the known ones (T/2 for the
    backward difference, 1/(2 pi fc) for the filter); the Kalman filter is
    far less noisy than both."""
    log = tmp_path / "run.npz"
    cfg = str(PAPER / "fl-fast.yaml")
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "run",
            "--config",
            cfg,
            "--free-run",
            "--set",
            "plant.counts_per_rev=1000",
            "--log",
            str(log),
        ],
        capture_output=True,
        text=True,
        env=cli_env(),
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "velocity",
            "compare",
            str(log),
            "--from",
            "1",
            "--json",
        ],
        capture_output=True,
        text=True,
        env=cli_env(),
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    import json

    res = json.loads(p.stdout)
    assert res["replay_error_rad_s"] == 0.0
    assert res["resolution_rad"] == pytest.approx([2 * math.pi / 1000] * 2)
    m = res["methods"]
    assert m["difference"]["run's own"] and not m["kalman-plant"]["run's own"]
    zp = {k: v["zero_phase"] for k, v in m.items()}
    for j in range(2):
        assert zp["difference"][j]["lag_s"] == pytest.approx(0.5e-3, abs=0.2e-3)
        assert zp["filtered"][j]["lag_s"] == pytest.approx(1 / (2 * math.pi * 50), abs=0.4e-3)
        for k in ("kalman-plant", "kalman-acceleration"):
            assert zp[k][j]["noise"] < 0.2 * zp["filtered"][j]["noise"], (k, j)
            assert zp[k][j]["lag_s"] < 5e-3
    # against the true velocity (the simulated rig records it)
    tr = m["kalman-plant"]["true"]
    assert tr[0]["rms"] < 0.1 and tr[1]["rms"] < 0.1
    # the text form names every method
    p = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "velocity", "compare", str(log)],
        capture_output=True,
        text=True,
        env=cli_env(),
        cwd=tmp_path,
    )
    assert p.returncode == 0
    for word in ("backward difference", "filtered 50 Hz", "const. accel.", "plant model"):
        assert word in p.stdout
    # a missing run is an error without a traceback
    p = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "velocity", "compare", str(tmp_path / "nope.frlog")],
        capture_output=True,
        text=True,
        env=cli_env(),
        cwd=tmp_path,
    )
    assert p.returncode == 1 and "Traceback" not in p.stderr


def test_velocity_compare_on_a_combined_io_board_run_matches_its_records():
    """Through the simulated board with one insnlist per tick the positions
    are dated one tick back and the plant model predicts with the torque of
    two ticks before: the replay reproduces the run exactly."""
    from furuta_rt.study import velocity_replay

    raw = config.load_config(CONFIGS / "rig" / "s626-simulated.yaml").to_dict()
    config.apply_override(raw, "backend.simulated.time_base=ticks")
    config.apply_override(raw, "experiment.duration_s=3.0")
    config.apply_override(raw, "experiment.window_s=[1.0, 3.0]")
    cfg = config.validate(raw)
    assert cfg.backend.s626.io == "combined"
    rec = experiment.free_run(cfg).records
    dq = velocity_replay.replay(rec, cfg)
    assert np.array_equal(dq[:, 0], rec["dq1_est"]) and np.array_equal(dq[:, 1], rec["dq2_est"])
    ref, _ = nk.replay(rec, 1e-3, kalman.gains(cfg), "plant", samples_at_write=True)
    assert close_per_step(rec["dq1_est"], ref[:, 0]) <= 1e-12


def test_report_table2_has_a_kalman_row():
    from furuta_rt.study import report

    runs, _ = report.run_all(omegas=(2.5,), duration_s=2.0)
    variants = {
        name: report.run_all(omegas=(2.5,), duration_s=2.0, overrides=ov)[0]
        for name, ov in report.VARIANTS.items()
    }
    t2 = report.table2(runs, variants)
    block = t2["omega=2.5"]
    assert set(block["sim_kalman_velocity"]) == {"pid", "ot", "fl"}
    assert block["sim_kalman_velocity"]["fl"]["rms_tau"] < block["sim"]["fl"]["rms_tau"]
    md = report.table2_markdown(t2)
    assert "| kalman velocity |" in md and "| filtered velocity |" in md


def test_velocity_compare_finds_a_run_log_in_the_log_directory(tmp_path, monkeypatch):
    """A daemon's run log (.frlog) by name from the log directory; --set
    changes the replayed noise (the run's own method no longer matches)."""
    import json

    from furuta_rt.engine import logs

    cfg = paper_cfg(
        "fl-fast", *kalman_sets(1000), "experiment.duration_s=3.0", "experiment.window_s=[1.0, 3.0]"
    )
    rec = experiment.free_run(cfg).records
    logdir = tmp_path / "logs"
    monkeypatch.setenv("LOGS_DIRECTORY", str(logdir))
    w = logs.create_run(logdir, cfg, logs.header(cfg))
    w.records(rec[:1500])
    w.records(rec[1500:])
    w.close()
    env = {**cli_env(), "LOGS_DIRECTORY": str(logdir)}
    p = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "velocity", "compare", "latest", "--json"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    assert res["run"].endswith(".frlog") and res["replay_error_rad_s"] == 0.0
    assert res["methods"]["kalman-plant"]["run's own"]
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "velocity",
            "compare",
            "latest",
            "--json",
            "--set",
            "velocity.kalman.plant_process_noise=[1.0, 1.0]",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    res = json.loads(p.stdout)
    assert res["replay_error_rad_s"] > 1e-3 and "q [1, 1]" in res["run_method"]
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "velocity",
            "compare",
            "latest",
            "--set",
            "velocity.kalman.plant_process_noise=[-1, 1]",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    assert p.returncode == 2 and "velocity.kalman.plant_process_noise" in p.stderr


def test_the_plant_model_on_the_real_board_is_a_warning_not_on_the_simulated_one():
    from furuta_rt.engine import checks as validate

    def warned(raw: dict) -> bool:
        cfg = config.validate(raw)
        return any(
            f.path == "velocity.kalman.model" and f.level == "warning"
            for f in validate.findings(cfg)
        )

    raw = config.load_config(CONFIGS / "rig" / "s626-simulated.yaml").to_dict()
    assert config.validate(raw).velocity.kalman.model == "plant" and not warned(raw)
    config.apply_override(raw, "backend.s626.library=libcomedi.so.0")
    assert warned(raw)
    config.apply_override(raw, "velocity.kalman.model=acceleration")
    assert not warned(raw)
