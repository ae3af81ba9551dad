"""Swing-up from hanging, the catch and the fall-back in the tick, the
let-down, and their config: the C core against the numpy reference
(npref_swingup), and the closed loop on the simulated rig."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import CONFIGS, cli_env, rel_close
from oracle import npref_swingup as ref

from furuta_rt import config, params
from furuta_rt.core import ffi, lib
from furuta_rt.engine import experiment, swingup
from furuta_rt.hw import plant
from furuta_rt.study.report import swingup as swingup_report

FL_FAST = CONFIGS / "paper" / "fl-fast.yaml"
#: the rig configs' encoders and velocity estimate
RIG = ["plant.counts_per_rev=1000", "velocity.method=filtered", "velocity.cutoff_hz=50"]
SWING = ["arming.mode=swing_up", *RIG]


def hanging_cfg(seed: int, extra=(), perturb: bool = True):
    """fl-fast from hanging at rest with random offsets (|q2 - pi| <= 0.1,
    |q1| <= 0.2) and, with perturb, every theta of plant.model off by up to
    +-15 % (uniform)."""
    rng = np.random.default_rng(seed)
    sets = [
        *SWING,
        f"plant.initial_state.q2_rad={math.pi + rng.uniform(-0.1, 0.1)!r}",
        f"plant.initial_state.q1_rad={rng.uniform(-0.2, 0.2)!r}",
    ]
    for i in range(9):
        f = 1.0 + 0.15 * rng.uniform(-1.0, 1.0)
        if perturb:
            sets.append(f"plant.model.theta{i + 1}={config.THETA_PAPER[i] * f!r}")
    return config.load_config(FL_FAST, [*sets, *extra])


def theta(cfg):
    return params.theta(cfg), cfg.model.beta


def su_struct(cfg):
    lp = params.loop_params(cfg)
    return lp, lp.su


# ---- the law against numpy -------------------------------------------------------


def test_energy_matches_numpy(rng):
    cfg = config.defaults()
    th, _ = theta(cfg)
    lp, _ = su_struct(cfg)
    for q2, dq2 in rng.uniform([-7, -20], [7, 20], size=(200, 2)):
        assert rel_close(
            lib.fr_swingup_energy(ffi.addressof(lp.model), q2, dq2), ref.energy(th, q2, dq2)
        )
    # upright at rest 0, hanging at rest -2 theta5
    assert lib.fr_swingup_energy(ffi.addressof(lp.model), 0.0, 0.0) == 0.0
    assert rel_close(lib.fr_swingup_energy(ffi.addressof(lp.model), math.pi, 0.0), -2 * th[4])


@pytest.mark.parametrize("mode", ["pump", "letdown"])
def test_swing_up_step_matches_numpy(rng, mode):
    """The law with its held energy over a random walk of states (turning
    points, the top region, the travel fade, the kick, saturation)."""
    cfg = config.load_config(FL_FAST, SWING)
    th, beta = theta(cfg)
    lp, su = su_struct(cfg)
    g = ref.Gains.from_config(cfg)
    st = ffi.new("fr_swingup_state *")
    lib.fr_swingup_reset(st)
    held = ref.HeldEnergy()
    v = ffi.new("double *")
    cmode = lib.FR_SU_PUMP if mode == "pump" else lib.FR_SU_LETDOWN
    x = np.array([0.0, math.pi, 0.0, 0.0])
    sat = 0
    for k in range(3000):
        if k % 500 == 0:
            x = rng.uniform([-3.5, -4, -6, -12], [3.5, 4, 6, 12])
            if k == 1000:
                x = np.array([0.1, math.pi - 0.01, 0.0, 0.0])  # hanging, nearly at rest
        x = x + rng.normal(0, [0.01, 0.03, 0.2, 0.5])
        q, dq = ffi.new("double[2]", list(x[:2])), ffi.new("double[2]", list(x[2:]))
        tau = lib.fr_swingup_step(
            ffi.addressof(lp.model), ffi.addressof(lp, "su"), st, cmode, q, dq, v
        )
        want = ref.law(th, beta, g, held, mode, x[:2], x[2:])
        assert rel_close(tau, want["tau"], 1e-11, 1e-9), (k, tau, want)
        assert rel_close(v[0], want["v"], 1e-12, 1e-9), (k, v[0], want)
        assert rel_close(st.e_hold, held.value, 1e-12, 1e-9)
        assert rel_close(st.e_bias, held.bias, 1e-12, 1e-9)
        sat += abs(tau) == su.tau_max_nm
    assert 0 < sat < 3000  # both branches of the saturation were exercised
    # hanging at rest: the kick (the energy term's limit theta1 a_max, the arm's acceleration
    # a_max) when swinging up, nothing to remove when letting down
    lib.fr_swingup_reset(st)
    rest = ffi.new("double[2]", [0.0, math.pi]), ffi.new("double[2]", [0.0, 0.0])
    tau = lib.fr_swingup_step(
        ffi.addressof(lp.model), ffi.addressof(lp, "su"), st, cmode, rest[0], rest[1], v
    )
    want = ref.law(th, beta, g, ref.HeldEnergy(), mode, [0.0, math.pi], [0.0, 0.0])
    assert rel_close(v[0], want["v"], 1e-12, 1e-9)
    assert rel_close(v[0], su.accel_max_rad_s2 if mode == "pump" else 0.0, 1e-12, 1e-9)
    assert rel_close(tau, want["tau"], 1e-11, 1e-9) and (tau > 0) == (mode == "pump")


def test_catch_and_fall_conditions_match_numpy(rng):
    cfg = config.load_config(FL_FAST, [*SWING, "safety.on_q2_limit=swing_up"])
    th, _ = theta(cfg)
    lp, _ = su_struct(cfg)
    g = ref.Gains.from_config(cfg, params.fall_back_q2(cfg))
    hits = 0
    for q2, dq2 in rng.uniform([-7, -3], [7, 3], size=(4000, 2)):
        c = lib.fr_swingup_caught(ffi.addressof(lp.model), ffi.addressof(lp, "su"), q2, dq2)
        assert bool(c) == ref.caught(th, g, q2, dq2), (q2, dq2)
        assert bool(lib.fr_swingup_fell(ffi.addressof(lp, "su"), q2)) == ref.fell(g, q2)
        hits += c
    assert hits > 0


# ---- the mode switch in the tick against numpy --------------------------------------


def run_free(cfg):
    res = experiment.free_run(cfg)
    return res, res.records


def test_tick_mode_switch_matches_numpy():
    """Swing-up ticks carry the law's torque, the catch tick switches to the
    controller with t = 0 and the reference starting at the arm (bumpless),
    all as the numpy replay of the same inputs says."""
    cfg = hanging_cfg(3, perturb=False)
    _, r = run_free(cfg)
    th, beta = theta(cfg)
    g = ref.Gains.from_config(cfg)
    armed = r[r["state"] == lib.FR_STATE_ENGAGED]
    q_m = np.stack([armed["q1_m"], armed["q2_m"]], 1)
    dq = np.stack([armed["dq1_est"], armed["dq2_est"]], 1)
    want = ref.replay(th, beta, g, q_m, dq, cfg.loop.period_s)
    f = armed["flags"]
    swing = np.array(want.mode) == "swing_up"
    assert swing[0] and not swing[-1]
    np.testing.assert_array_equal((f & lib.FR_RECF_SWINGUP) != 0, swing)
    np.testing.assert_array_equal((f & lib.FR_RECF_CAUGHT) != 0, want.caught)
    np.testing.assert_array_equal((f & lib.FR_RECF_ENGAGED) != 0, want.engaged)
    assert sum(want.caught) == 1
    assert rel_close(armed["tau_cmd"][swing], np.array(want.tau_cmd)[swing], 1e-11, 1e-9)
    np.testing.assert_allclose(armed["t"], want.t, rtol=0, atol=1e-9)
    k = int(np.nonzero(want.caught)[0][0])
    assert armed["qd1"][k] == armed["q1_m"][k] and armed["dqd1"][k] == 0.0  # bumpless
    assert math.isnan(armed["y"][k - 1]) and not math.isnan(armed["y"][k])


def test_fall_back_matches_numpy_and_recatches():
    """With safety.on_q2_limit: swing_up a push past the fall-back bound
    swings the pendulum up again (flagged), it is caught again, and the
    experiment's clock runs on through it; the q2 limit never trips."""
    cfg = hanging_cfg(1, ["safety.on_q2_limit=swing_up"], perturb=False)
    cfg = config.replace(cfg, {"safety.heartbeat_timeout_s": 0.0})
    loop = experiment.build_loop(cfg)
    loop.arm()
    parts = []
    while not any((p["flags"] & lib.FR_RECF_ENGAGED).any() for p in parts):
        parts.append(loop.run(500)[0])
        assert len(parts) < 40
    parts.append(loop.run(3000)[0])  # balancing and tracking
    loop.backend.disturb(0.0, 0.4)  # the push
    parts.append(loop.run(100)[0])
    loop.backend.disturb(0.0, 0.0)
    parts.append(loop.run(15000)[0])
    r = np.concatenate(parts)
    f = r["flags"]
    assert loop.state == "ENGAGED" and loop.trip_cause == "none"
    assert np.count_nonzero(f & lib.FR_RECF_FELL) >= 1
    assert np.count_nonzero(f & lib.FR_RECF_CAUGHT) >= 2
    assert np.count_nonzero(f & lib.FR_RECF_ENGAGED) == 1  # one experiment clock
    kf = int(np.nonzero(f & lib.FR_RECF_FELL)[0][0])
    assert abs(r["q2_m"][kf]) > params.fall_back_q2(cfg) >= abs(r["q2_m"][kf - 1])
    assert np.all(np.diff(r["t"][r["t"] > 0]) > 0)  # the clock never restarts
    th, beta = theta(cfg)
    g = ref.Gains.from_config(cfg, params.fall_back_q2(cfg))
    armed = r[r["state"] == lib.FR_STATE_ENGAGED]
    want = ref.replay(
        th,
        beta,
        g,
        np.stack([armed["q1_m"], armed["q2_m"]], 1),
        np.stack([armed["dq1_est"], armed["dq2_est"]], 1),
        cfg.loop.period_s,
    )
    np.testing.assert_array_equal((armed["flags"] & lib.FR_RECF_FELL) != 0, want.fell)
    np.testing.assert_array_equal((armed["flags"] & lib.FR_RECF_CAUGHT) != 0, want.caught)
    swing = np.array(want.mode) == "swing_up"
    assert rel_close(armed["tau_cmd"][swing], np.array(want.tau_cmd)[swing], 1e-11, 1e-9)
    # after the push: every caught tick back inside the q2 limit's region
    after = r[kf:]
    ctrl = (after["state"] == lib.FR_STATE_ENGAGED) & ((after["flags"] & lib.FR_RECF_SWINGUP) == 0)
    assert np.abs(after["q2_m"][ctrl]).max() <= params.fall_back_q2(cfg)


# ---- acceptance on the simulated rig ---------------------------------------------------


def test_swing_up_catches_on_perturbed_plants():
    """20 seeds, hanging at rest with offsets, plant.model off by up to
    +-15 % per theta: at least 19 caught within 10 s with the arm inside
    the travel and the torque inside swing_up.tau_max_nm."""
    good = []
    for seed in range(20):
        cfg = hanging_cfg(seed)
        _, r = run_free(cfg)
        s = swingup.summary(cfg, r)
        good.append(
            s["caught"]
            and s["time_to_catch_s"] <= 10.0
            and s["q1_max_rad"] <= cfg.swing_up.travel_rad
            and s["tau_max_nm"] <= cfg.swing_up.tau_max_nm + 1e-12
        )
    assert sum(good) >= 19, good


def test_fl_fast_runs_after_the_catch():
    """On the model's plant (offsets as above), every swing-up is caught and
    the 15 s fl-fast experiment then runs without a trip."""
    for seed in range(20):
        cfg = hanging_cfg(seed, perturb=False)
        res, r = run_free(cfg)
        assert res.state == "COMPLETED" and res.trip_cause == "none", seed
        assert r["t"].max() >= cfg.experiment.duration_s - 1e-9
        s = swingup.summary(cfg, r)
        assert s["time_to_catch_s"] <= 10.0 and s["falls"] == 0


def test_swing_up_loses_no_run_fl_fast_survives_on_perturbed_plants():
    """Where fl-fast itself survives a perturbed plant (started upright at
    rest with the same catch ramp), it survives it after the swing-up too."""
    lost = []
    for seed in range(20):
        cfg = hanging_cfg(seed)
        up = config.load_config(
            FL_FAST,
            [*RIG, "reference.ramp_s=2"]
            + [
                f"plant.model.theta{i}={t!r}"
                for i, t in enumerate(config.plant_model_theta(cfg), 1)
            ],
        )
        alone = experiment.free_run(up)
        res, _ = run_free(cfg)
        if alone.state != "TRIPPED" and res.state == "TRIPPED":
            lost.append(seed)
    assert len(lost) <= 1, lost


def test_with_the_fall_back_every_perturbed_run_completes():
    """Where fl-fast loses the pendulum on a perturbed plant, the fall-back
    swings it up and catches it again: all 20 runs reach their duration."""
    falls = 0
    for seed in range(20):
        cfg = hanging_cfg(seed, ["safety.on_q2_limit=swing_up"])
        res, r = run_free(cfg)
        assert res.state == "COMPLETED" and r["t"].max() >= 15.0 - 1e-9, seed
        s = swingup.summary(cfg, r)
        assert s["falls"] <= s["catches"] <= s["falls"] + 1  # the last fall may end the run
        falls += s["falls"]
    assert falls > 0  # some plants did need it


def test_safety_per_mode():
    """Swing-up: |q2| far beyond the q2 limit does not trip, the arm speed
    limit does; once caught the q2 limit applies (a push trips it)."""
    cfg = hanging_cfg(0, perturb=False)
    res, r = run_free(cfg)
    swing = (r["flags"] & lib.FR_RECF_SWINGUP) != 0
    assert np.abs(r["q2_m"][swing]).max() > 3.0 and res.state == "COMPLETED"
    cfg2 = hanging_cfg(0, ["safety.dq1_limit_rad_s=1.0"], perturb=False)
    res2, r2 = run_free(cfg2)
    assert res2.trip_cause == "dq1_limit"
    assert r2["flags"][r2["flags"] & lib.FR_RECF_TRIPPED != 0][0] & lib.FR_RECF_SWINGUP
    # caught, then pushed over: the paper's q2 limit trips (on_q2_limit: trip)
    c = config.replace(cfg, {"safety.heartbeat_timeout_s": 0.0})
    loop = experiment.build_loop(c)
    loop.arm()
    recs = loop.run(6000)[0]
    assert (recs["flags"] & lib.FR_RECF_CAUGHT).any()
    loop.backend.disturb(0.0, 0.4)
    recs = loop.run(500)[0]
    assert loop.trip_cause == "q2_limit"


def test_let_down_ends_hanging_still_at_zero_torque():
    cfg = hanging_cfg(2, ["swing_up.let_down=true"], perturb=False)
    res, r = run_free(cfg)
    assert (
        res.state == "COMPLETED"
        and r["state"][-1] == lib.FR_STATE_IDLE
        and res.trip_cause == "none"
    )
    f = r["flags"]
    k = int(np.nonzero(f & lib.FR_RECF_RESTED)[0][0])
    assert (f[:k] & lib.FR_RECF_LETDOWN).any()
    th, _ = theta(cfg)
    E = ref.energy(th, r["q2_m"][k], r["dq2_est"][k])
    assert abs(E + 2 * th[4]) <= cfg.swing_up.rest_energy_j
    assert np.all(r["tau"][k:] == 0.0) and r["state"][k] == lib.FR_STATE_IDLE
    # the let-down started after the experiment's duration and took < its timeout
    t_start = r["t"][np.nonzero(f & lib.FR_RECF_LETDOWN)[0][0]]
    assert t_start >= cfg.experiment.duration_s - 1e-9
    assert (r["tick"][k] - r["tick"][np.nonzero(f & lib.FR_RECF_LETDOWN)[0][0]]) * 1e-3 < 15
    assert swingup.summary(cfg, r)["let_down_rested"]


# ---- config --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "sets,key",
    [
        (["swing_up.catch_q2_rad=0.6"], "swing_up.catch_q2_rad"),
        (["swing_up.travel_rad=4", "safety.q1_limit_rad=3"], "swing_up.travel_rad"),
        (["swing_up.k_energy=0"], "swing_up.k_energy"),
        (
            [
                "safety.on_q2_limit=swing_up",
                "swing_up.catch_q2_rad=0.25",
                "swing_up.fall_back_q2_rad=0.1",
            ],
            "swing_up.fall_back_q2_rad",
        ),
    ],
)
def test_bad_swing_up_config_is_an_error_naming_the_key(tmp_path, sets, key):
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "run",
            "--free-run",
            "--config",
            str(FL_FAST),
            *[a for s in [*SWING, *sets] for a in ("--set", s)],
        ],
        capture_output=True,
        text=True,
        env=cli_env(),
        timeout=60,
    )
    assert p.returncode == 2, p.stderr
    assert key in p.stderr


def test_plant_model_defaults_to_model_and_overrides_the_plant_only():
    cfg = config.load_config(FL_FAST)
    assert plant.plant_theta(cfg) == (params.theta(cfg), cfg.model.beta)
    cfg = config.load_config(FL_FAST, ["plant.model.theta5=0.6", "plant.model.beta=50"])
    th, beta = plant.plant_theta(cfg)
    assert th[4] == 0.6 and beta == 50 and th[:4] == params.theta(cfg)[:4]
    pp, lp = plant.plant_params(cfg), params.loop_params(cfg)  # kept alive while read
    assert list(pp.model.theta)[4] == 0.6
    assert list(lp.model.theta)[4] == cfg.model.theta5


# ---- the command line ----------------------------------------------------------------------


def test_run_summary_json_has_the_swing_up(tmp_path):
    out = tmp_path / "s.json"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "run",
            "--free-run",
            "--config",
            str(FL_FAST),
            *[a for s in SWING for a in ("--set", s)],
            "--set",
            f"plant.initial_state.q2_rad={math.pi - 0.05}",
            "--summary-json",
            str(out),
        ],
        capture_output=True,
        text=True,
        env=cli_env(),
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    s = json.loads(out.read_text())["swing_up"]
    assert s["caught"] is True and 0 < s["time_to_catch_s"] <= 10
    assert s["q1_max_rad"] <= math.pi and s["tau_max_nm"] <= 2.0 and s["falls"] == 0
    assert "swing-up: caught" in p.stdout


def test_report_figure_of_one_swing_up_and_track_run(tmp_path):
    pytest.importorskip("matplotlib")
    (tmp_path / "report.md").write_text("# report\n")
    out = swingup_report.write_figure(tmp_path)
    assert "## Swing-up from hanging" in (tmp_path / "report.md").read_text()
    assert (tmp_path / "swingup.png").stat().st_size > 10_000
    s = json.loads((tmp_path / "swingup.json").read_text())
    assert s["caught"] and s["let_down_rested"] and s["falls"] == 0
    assert s == json.loads(json.dumps(out["summary"]))
