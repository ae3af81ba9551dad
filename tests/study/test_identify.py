"""Identification on a simulated rig that is not the model: plant.model,
the arm PD kind and its hanging limits, the multisine reference, the fit
against an independent numpy fit (npref_identify), what the identified
model does for tau_fl, and every refusal (no excitation, a trip, an
ill-conditioned fit, limits the excitation would exceed)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, ROOT, rel_close
from oracle import npref_identify

from furuta_rt import config, params
from furuta_rt.config import THETA_PAPER
from furuta_rt.core import ctrl_in_struct, ffi, lib, trip_name
from furuta_rt.engine import experiment, logs
from furuta_rt.hw import plant
from furuta_rt.study import identify, regression

FL_FAST = CONFIGS / "paper" / "fl-fast.yaml"
#: the perturbed rig: every theta off Table I by 20-30 %, both signs
PERTURB = [1.25, 0.75, 1.2, 0.8, 1.3, 0.7, 1.3, 1.25, 0.75]
TRUE = [t * p for t, p in zip(THETA_PAPER, PERTURB)]
RIG = ["plant.counts_per_rev=1000"] + [f"plant.model.theta{i + 1}={TRUE[i]}" for i in range(9)]


def load(*sets: str) -> dict:
    return config.load_config(FL_FAST, [*RIG, *sets])


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "furuta_rt", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


def rig_args() -> list:
    return [a for s in RIG for a in ("--set", s)]


@pytest.fixture(scope="module")
def runs():
    cfg = load()
    return cfg, [identify.run_excitation(identify.excitation_config(cfg, v)) for v in (0, 1)]


# ---- plant.model: the simulated rig is not the model ----------------------------------


def test_plant_model_resolves_per_key_and_leaves_the_controller_alone():
    cfg = config.load_config(FL_FAST, ["plant.model.theta5=0.6", "plant.model.beta=50"])
    th, beta = plant.plant_theta(cfg)
    assert th[4] == 0.6 and beta == 50.0
    assert th[:4] == list(THETA_PAPER[:4]) and th[5:] == list(THETA_PAPER[5:])  # null = model
    pp = plant.plant_params(cfg)
    assert list(pp.model.theta) == th and pp.model.beta == 50.0
    lp = params.loop_params(cfg)
    assert list(lp.model.theta) == list(THETA_PAPER) and lp.model.beta == 100.0


def test_plant_model_changes_the_simulated_rig_only():
    same = experiment.free_run(
        config.load_config(
            FL_FAST, [f"plant.model.theta{i + 1}={THETA_PAPER[i]}" for i in range(9)]
        )
    )
    base = experiment.free_run(config.load_config(FL_FAST))
    other = experiment.free_run(config.load_config(FL_FAST, ["plant.model.theta1=0.08"]))
    assert np.array_equal(same.records["q1"], base.records["q1"])
    assert not np.allclose(other.records["q1"], base.records["q1"], atol=1e-6)


def test_plant_model_reaches_the_simulated_board(tmp_path):
    from furuta_rt.hw import s626, simboard

    cfg = config.load_config(CONFIGS / "rig" / "s626-simulated.yaml", ["plant.model.theta2=0.02"])
    s626.prepare_simulated(cfg, reset=True)
    b = simboard.SimBoard(simboard.state_path_for("/dev/comedi0"))
    st = simboard.SimboardState()
    assert b.lib.simboard_read_state(simboard._b(b.path), __import__("ctypes").byref(st)) == 0
    assert list(st.params.plant.model.theta) == pytest.approx(
        [0.0619, 0.02, *THETA_PAPER[2:]], rel=1e-15
    )


def test_plant_model_must_be_positive_definite():
    from furuta_rt.engine import checks as validate

    cfg = config.load_config(FL_FAST, ["plant.model.theta3=0.05"])
    errs = [f for f in validate.findings(cfg) if f.level == "error"]
    assert any(f.path == "plant.model" and "theta1·theta4" in f.allowed for f in errs)


# ---- the arm PD and the multisine, against numpy ---------------------------------------


def test_armpd_is_a_plain_pd(rng):
    c = ffi.new("fr_ctrl_params *")
    c.kind = lib.FR_CTRL_ARMPD
    c.armpd.kp, c.armpd.kd = 1.2, 0.05
    p = ffi.new("fr_params *")
    y = ffi.new("double *")
    st = ffi.new("fr_ctrl_state *")
    for _ in range(50):
        q, dq = rng.uniform(-3, 3, 2), rng.uniform(-10, 10, 2)
        qd, dqd, ddqd = rng.uniform(-2, 2, 3)
        tau = lib.fr_ctrl_step(p, c, st, ctrl_in_struct(q, dq, qd, dqd, ddqd), y)
        assert rel_close(tau, 1.2 * (qd - q[0]) + 0.05 * (dqd - dq[0]))
        assert math.isnan(y[0])
    assert lib.fr_ctrl_hanging(lib.FR_CTRL_ARMPD) == 1
    assert all(
        lib.fr_ctrl_hanging(k) == 0
        for k in (lib.FR_CTRL_FL, lib.FR_CTRL_PID, lib.FR_CTRL_OT, lib.FR_CTRL_NONE)
    )
    c.armpd.kp = -1.0
    assert lib.fr_ctrl_check(c) == lib.FR_EINVAL


def test_multisine_reference_against_numpy(rng):
    r = ffi.new("fr_ref_params *")
    r.shape = lib.FR_REF_MULTISINE
    r.offset_rad = 0.3
    n = 7
    a, w, ph = rng.uniform(0, 1, n), rng.uniform(0, 20, n), rng.uniform(-3, 3, n)
    r.n_tones = n
    r.tone_amp_rad[0:n], r.tone_omega_rad_s[0:n], r.tone_phase_rad[0:n] = list(a), list(w), list(ph)
    assert lib.fr_ref_check(r) == lib.FR_OK
    out = ffi.new("fr_ref_out *")
    for t in rng.uniform(0, 30, 20):
        lib.fr_ref_eval(r, t, out)
        arg = w * t + ph
        assert rel_close(out.qd1, 0.3 + np.sum(a * np.sin(arg)))
        assert rel_close(out.dqd1, np.sum(a * w * np.cos(arg)), atol_scale=1e-9)
        assert rel_close(out.ddqd1, -np.sum(a * w * w * np.sin(arg)), atol_scale=1e-9)
    r.n_tones = 17
    assert lib.fr_ref_check(r) == lib.FR_EINVAL


def test_hanging_kind_skips_only_the_q2_limit():
    cfg = identify.excitation_config(load(), 0)
    # the upright limit; the pendulum hangs at pi
    cfg = config.replace(cfg, {"safety.q2_limit_rad": 0.5})
    res = experiment.free_run(config.replace(cfg, {"experiment.duration_s": 3.0}))
    assert res.state == "COMPLETED" and res.trip_cause == "none"
    cfg = config.replace(cfg, {"safety.q1_limit_rad": 0.3})  # the arm's limit still trips
    res = experiment.free_run(cfg)
    assert res.trip_cause == "q1_limit"
    fl = load("safety.q2_limit_rad=0.5", "plant.initial_state.q2_rad=3.1")
    assert experiment.free_run(fl).trip_cause == "q2_limit"  # upright kinds keep it


def test_excitation_stays_inside_the_rig_configs_limits():
    """The documented defaults fit configs/rig/s626.yaml's limits, on its model."""
    raw = yaml.safe_load((CONFIGS / "rig" / "s626.yaml").read_text())
    raw["backend"] = {"kind": "sim"}  # its limits and model, on the simulated rig
    cfg = config.validate(raw)
    for v in (0, 1):
        assert identify.check_limits(cfg, identify.excitation_config(cfg, v)) == []


# ---- the fit ---------------------------------------------------------------------------


def test_identify_recovers_the_perturbed_rig(runs):
    cfg, (fit_run, val_run) = runs
    assert fit_run.tripped == "" and val_run.tripped == ""
    assert np.ptp(fit_run.q2) > 1.0  # the pendulum swings widely enough for theta2
    res = identify.identify_runs(fit_run, val_run, cfg)
    err = [(res.theta[i] - TRUE[i]) / TRUE[i] for i in range(9)]
    print(
        "relative errors",
        ["%+.2f%%" % (100 * e) for e in err],
        "cond",
        res.cond,
        res.validation,
        "poorly determined",
        res.poorly_determined,
    )
    for i in range(5):
        assert abs(err[i]) < 0.03, f"theta{i + 1}"
    for i in (5, 7):
        assert abs(err[i]) < 0.10, f"theta{i + 1}"
    for i in (6, 8):
        assert abs(err[i]) < 0.30 or f"theta{i + 1}" in res.poorly_determined
    assert res.cond < cfg.identify.max_cond
    assert res.validation["npe_torque"] < 0.1
    assert all(c["ok"] for c in res.checks.values() if c.get("required", True))


def test_fit_agrees_with_an_independent_numpy_fit(runs):
    cfg, (fit_run, _) = runs
    ic = cfg.identify
    P1, y1, P2 = identify.regressor(fit_run, 1e-3, 100.0, ic)
    ours = identify.fit(P1, y1, P2)
    X, y = npref_identify.regressor(
        fit_run.q1,
        fit_run.q2,
        fit_run.tau,
        1e-3,
        100.0,
        ic.smooth_hz,
        ic.filter_lambda_1_s,
        ic.drop_s,
        fit_run.tau_delay,
    )
    ref = npref_identify.fit(X, y)
    assert rel_close(ours.theta, ref["theta"], rtol=1e-8)
    assert ours.cond == pytest.approx(ref["cond"], rel=1e-8)
    # the numpy fit alone meets the acceptance bounds too
    assert np.all(np.abs(ref["theta"][:5] / TRUE[:5] - 1) < 0.03)


def _stalled(recs, blocks):
    """The records with blocks (first index, length) of ticks taken out: the
    loop missed those periods (as after a stall of its machine)."""
    keep = np.ones(len(recs), bool)
    for a, n in blocks:
        keep[a : a + n] = False
    return recs[keep]


def test_missed_periods_are_filled_or_left_out(runs):
    """A loop that missed periods (overruns: no records while the plant moved
    on) identifies as one that did not: single missed periods are filled on
    the tick grid, and the rows that a stall of 150 ms spoils are left out
    (kept, filled by straight lines, they put theta1..theta5 11 % off).
    Taken together as if they were consecutive, the same records put
    theta1..theta5 several per cent off."""
    cfg, (fit_run, val_run) = runs
    xcfg = identify.excitation_config(cfg, 0)
    recs = experiment.free_run(xcfg).records
    a = int(np.nonzero(recs["state"] == lib.FR_STATE_ENGAGED)[0][0])
    T = cfg.loop.period_s
    stalls = [(a + int(s / T), 150) for s in np.linspace(3.0, 17.0, 6)]
    stalls.append((a + int(9.95 / T), 100))  # across the middle, where --from-log splits
    singles = [(a + k, 1) for k in range(2000, 17000, 97)]
    stalled = _stalled(recs, stalls + singles)
    run = identify.run_from_records(stalled, "stalled", trip_name, identify.torque_delay(xcfg))
    assert run.missed == len(recs) - len(stalled) > 1000 and len(run.t) == len(fit_run.t)
    assert np.allclose(run.t, fit_run.t, rtol=0, atol=1e-9)  # back on the tick grid
    halves = identify.split_run(run)  # `--from-log` of one run: each half its own gaps
    assert sum(h.missed for h in halves) == run.missed
    ic = cfg.identify
    whole_mask = identify.spoiled(run, T, ic)
    n0 = len(halves[0].t)
    for h, part in zip(halves, (whole_mask[:n0], whole_mask[n0:])):
        assert np.array_equal(identify.spoiled(h, T, ic), part)  # a gap near the split too
    whole = identify.identify_runs(fit_run, val_run, cfg)
    res = identify.identify_runs(run, val_run, cfg)
    assert res.runs["fit"]["missed_periods"] == run.missed
    for i in range(5):
        assert res.theta[i] == pytest.approx(whole.theta[i], rel=0.01), f"theta{i + 1}"
    # what the gaps do when nobody looks at them
    blind = identify.Run(
        *(np.asarray(stalled[c], float)[run_slice(stalled)] for c in ("t", "q1_m")),
        np.unwrap(np.asarray(stalled["q2_m"], float)[run_slice(stalled)]),
        *(np.asarray(stalled[c], float)[run_slice(stalled)] for c in ("tau", "qd1")),
        tau_delay=run.tau_delay,
    )
    off = identify.identify_runs(blind, val_run, cfg)
    assert max(abs(off.theta[i] / whole.theta[i] - 1) for i in range(5)) > 0.03


def test_the_tick_grid_of_records_that_missed_periods():
    """Ticks 0 1 2 5 6: ticks 3 and 4 were missed.  The torque of tick 2 was
    held through them; with io: combined a record's encoders were read with
    the previous record's DAC write, so the record of tick 5 holds positions
    of tick 2's write: grid index 3 (one period after tick 2, as every
    record's positions sit one period after their reading)."""
    grid, kq, held, gaps = regression.tick_grid(np.array([0, 1, 2, 5, 6]))
    assert list(grid) == [0, 1, 2, 3, 4, 5, 6] and list(kq) == [0, 1, 2, 5, 6]
    assert list(held) == [0, 1, 2, 2, 2, 3, 4] and gaps.tolist() == [[3, 2]]
    _, kq, _, _ = regression.tick_grid(np.array([0, 1, 2, 5, 6]), at_write=True)
    assert list(kq) == [0, 1, 2, 3, 6]
    _, _, _, none = regression.tick_grid(np.arange(5))
    assert none.shape == (0, 2)


def run_slice(recs):
    eng = np.nonzero(recs["state"] == lib.FR_STATE_ENGAGED)[0]
    return slice(int(eng[0]), int(eng[-1]) + 1)


def test_a_run_stalled_too_often_is_refused(runs):
    """Stalls that leave under 2 s of rows to fit: refused, saying how many
    periods the loop missed and what to do."""
    cfg, (_, val_run) = runs
    xcfg = identify.excitation_config(cfg, 0)
    recs = experiment.free_run(xcfg).records
    a = int(np.nonzero(recs["state"] == lib.FR_STATE_ENGAGED)[0][0])
    stalled = _stalled(recs, [(a + k, 40) for k in range(1500, 19000, 500)])
    run = identify.run_from_records(stalled, "stalled", trip_name, identify.torque_delay(xcfg))
    with pytest.raises(identify.IdentifyError, match=r"stalls of the loop \(\d+ missed periods"):
        identify.identify_runs(run, val_run, cfg)


def test_identified_model_tracks_as_the_true_one(runs, capsys):
    cfg, (fit_run, val_run) = runs
    res = identify.identify_runs(fit_run, val_run, cfg)
    mav = {}
    for name, th in (("true", TRUE), ("identified", res.theta), ("Table I", None)):
        sets = [f"model.theta{i + 1}={th[i]}" for i in range(9)] if th else []
        r = experiment.free_run(load(*sets))
        assert r.state == "COMPLETED"
        mav[name] = r.indexes["mav_e"]
    with capsys.disabled():
        print(
            f"\nfl-fast on the perturbed rig, MAV{{e}}: true theta {mav['true']:.4f}, "
            f"identified {mav['identified']:.4f}, Table I (wrong model) {mav['Table I']:.4f} rad"
        )
    assert mav["identified"] == pytest.approx(mav["true"], rel=0.03)


def test_identify_cli_writes_the_model_and_json(tmp_path):
    out, js = tmp_path / "model.yaml", tmp_path / "id.json"
    proc = cli(
        "identify", "--config", str(FL_FAST), *rig_args(), "--out", str(out), "--json", str(js)
    )
    assert proc.returncode == 0, proc.stderr
    d = json.loads(js.read_text())
    assert set(d) >= {"theta", "theta_std", "cond", "validation", "checks"}
    assert len(d["theta"]) == 9 and len(d["theta_std"]) == 9
    model = yaml.safe_load(out.read_text())["model"]
    assert [model[f"theta{i}"] for i in range(1, 10)] == pytest.approx(d["theta"], rel=1e-5)
    assert model["beta"] == 100
    # ready to use: the model section in a config runs tau_fl
    cfgfile = tmp_path / "rig.yaml"
    raw = yaml.safe_load(FL_FAST.read_text())
    raw["model"] = model
    cfgfile.write_text(yaml.safe_dump(raw))
    assert cli("check", "--config", str(cfgfile)).returncode == 0


# ---- refusals: a clear message, no model written -----------------------------------------


def test_limits_the_excitation_would_exceed(tmp_path):
    out = tmp_path / "model.yaml"
    proc = cli(
        "identify",
        "--config",
        str(FL_FAST),
        *rig_args(),
        "--set",
        "safety.q1_limit_rad=1.0",
        "--set",
        "safety.tau_max_nm=0.5",
        "--out",
        str(out),
    )
    assert proc.returncode == 2
    assert "safety.q1_limit_rad = 1" in proc.stderr and "safety.tau_max_nm = 0.5" in proc.stderr
    assert "no model written" in proc.stderr and "no run was started" in proc.stderr
    assert not out.exists()


def _npz_of(cfg: dict, path) -> str:
    res = experiment.free_run(cfg)
    logs.write_npz(path, res.records, cfg)
    return str(path)


def test_log_without_excitation(tmp_path):
    const = _npz_of(load("reference.shape=constant"), tmp_path / "const.npz")
    out = tmp_path / "model.yaml"
    proc = cli("identify", "--config", str(FL_FAST), "--from-log", const, "--out", str(out))
    assert proc.returncode == 1
    assert "no excitation" in proc.stderr and "no model written" in proc.stderr
    assert not out.exists()


def test_log_of_a_run_that_tripped(tmp_path):
    x = config.replace(identify.excitation_config(load(), 0), {"safety.q1_limit_rad": 0.4})
    tripped = _npz_of(x, tmp_path / "tripped.npz")
    ok = _npz_of(identify.excitation_config(load(), 1), tmp_path / "ok.npz")
    out = tmp_path / "model.yaml"
    proc = cli(
        "identify",
        "--config",
        str(FL_FAST),
        "--from-log",
        tripped,
        "--from-log",
        ok,
        "--out",
        str(out),
    )
    assert proc.returncode == 1
    assert "tripped: q1_limit" in proc.stderr and not out.exists()


def test_from_logs_identifies_like_the_runs(tmp_path, runs):
    cfg, (fit_run, val_run) = runs
    a = _npz_of(identify.excitation_config(cfg, 0), tmp_path / "a.npz")
    b = _npz_of(identify.excitation_config(cfg, 1), tmp_path / "b.npz")
    js = tmp_path / "id.json"
    proc = cli(
        "identify",
        "--config",
        str(FL_FAST),
        *rig_args(),
        "--from-log",
        a,
        "--from-log",
        b,
        "--json",
        str(js),
    )
    assert proc.returncode == 0, proc.stderr
    direct = identify.identify_runs(fit_run, val_run, cfg)
    assert json.loads(js.read_text())["theta"] == pytest.approx(direct.theta, rel=1e-12)


def test_ill_conditioned_fit(tmp_path):
    """beta = 0.001 s/rad makes tanh(beta dq) = beta dq to 1e-7: the Coulomb
    columns are the viscous ones again, and theta6/theta8 (theta7/theta9)
    cannot be told apart."""
    out = tmp_path / "model.yaml"
    proc = cli(
        "identify",
        "--config",
        str(FL_FAST),
        *rig_args(),
        "--set",
        "model.beta=0.001",
        "--set",
        "plant.model.beta=100",
        "--out",
        str(out),
    )
    assert proc.returncode == 1, proc.stdout
    assert "ill-conditioned" in proc.stderr and "identify.max_cond" in proc.stderr
    assert "no model written" in proc.stderr and not out.exists()


def test_identify_on_the_simulated_board_in_real_time(tmp_path):
    """The hardware path: both runs through the supervisor's arming (the
    catch window around the hanging position) on the simulated board in
    real time, 5 s each (limits that a shared VM's stalls could trip are
    off, as in the other real-time tests; 0.5 s dropped at each end leaves
    room for the rows a stall of the VM spoils)."""
    js = tmp_path / "id.json"
    sets = [
        "plant.model.theta1=0.077",
        "plant.model.theta5=0.66",
        "identify.duration_s=5",
        "identify.drop_s=0.5",
        "safety.tau_max_nm=1",
        "safety.max_consecutive_overruns=0",
        "safety.jump_limit_rad=0",
        "safety.heartbeat_timeout_s=2",
    ]
    proc = cli(
        "identify",
        "--config",
        str(CONFIGS / "rig" / "s626-simulated.yaml"),
        *[a for s in sets for a in ("--set", s)],
        "--json",
        str(js),
    )
    assert proc.returncode == 0, proc.stderr
    d = json.loads(js.read_text())
    assert d["runs"]["fit"]["source"].endswith(".frlog")  # a real-time run with its run log
    missed = {k: d["runs"][k]["missed_periods"] for k in ("fit", "validation")}
    assert d["theta"][0] == pytest.approx(0.077, rel=0.05), f"missed periods: {missed}"
    assert d["theta"][4] == pytest.approx(0.66, rel=0.05)
    # the two run logs identify the same, from the log directory by name
    names = [p.name for p in logs.list_runs(logs_dir())][-2:]
    assert len(names) == 2 and all("armpd" in n for n in names)
    js2 = tmp_path / "id2.json"
    proc = cli(
        "identify",
        "--config",
        str(CONFIGS / "rig" / "s626-simulated.yaml"),
        *[a for s in sets for a in ("--set", s)],
        "--from-log",
        names[0],
        "--from-log",
        names[1],
        "--json",
        str(js2),
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(js2.read_text())["theta"] == pytest.approx(d["theta"], rel=1e-9)


def logs_dir():
    import os
    from pathlib import Path

    return Path(os.environ["LOGS_DIRECTORY"])


def test_identification_absorbs_an_amplifier_gain_error():
    """The simulated board's amplifier gives 0.8 x what the config says: the
    identified theta is the true one / 0.8, and tau_fl on it tracks as on a
    board whose gain is right with the true theta (docs/commissioning.md, 5)."""
    board = CONFIGS / "rig" / "s626-simulated.yaml"
    # a smooth start: with the step start of the paper (de1(0) = omega) this heavier rig
    # loses the pendulum at 0.65 s under the rig config's Kalman estimate (docs/findings.md)
    rig = [f"plant.model.theta{i + 1}={TRUE[i]}" for i in range(9)] + [
        "backend.simulated.time_base=ticks",
        "reference.ramp_s=2",
    ]
    cfg = config.load_config(
        board, [*rig, "backend.simulated.amp_gain_factor=0.8", "safety.tau_max_nm=1"]
    )
    res = identify.identify_runs(
        *[identify.run_excitation(identify.excitation_config(cfg, v)) for v in (0, 1)], cfg
    )
    for i in range(5):
        assert res.theta[i] * 0.8 == pytest.approx(TRUE[i], rel=0.03), f"theta{i + 1}"
    ident = [f"model.theta{i + 1}={res.theta[i]}" for i in range(9)]
    true = [f"model.theta{i + 1}={TRUE[i]}" for i in range(9)]
    off = experiment.free_run(
        config.load_config(board, [*rig, *ident, "backend.simulated.amp_gain_factor=0.8"])
    )
    right = experiment.free_run(config.load_config(board, [*rig, *true]))
    assert off.state == right.state == "COMPLETED"
    assert off.indexes["mav_e"] == pytest.approx(right.indexes["mav_e"], rel=0.03)


def test_multisine_config_is_checked():
    from furuta_rt.engine import checks as validate

    cfg = config.load_config(
        FL_FAST,
        [
            "reference.shape=multisine",
            "reference.multisine.amplitudes_rad=[0.1, 0.2]",
            "reference.multisine.frequencies_hz=[1.0]",
            "reference.multisine.phases_rad=[0, 0]",
        ],
    )
    errs = {f.path for f in validate.findings(cfg) if f.level == "error"}
    assert "reference.multisine.frequencies_hz" in errs
    cfg = config.load_config(FL_FAST, ["reference.shape=multisine"])
    assert "reference.multisine.amplitudes_rad" in {
        f.path for f in validate.findings(cfg) if f.level == "error"
    }


def test_consistency_checks():
    ok = identify.consistency(THETA_PAPER)
    assert ok["M_positive_definite"]["ok"] and ok["positive_friction"]["ok"]
    assert not ok["theta4_gt_theta2"]["ok"]  # Table I itself: a note, not a refusal
    assert (
        identify.required_failures(
            identify.Result(list(THETA_PAPER), [0.0] * 9, 1.0, {}, ok, 100.0)
        )
        == []
    )
    bad = list(THETA_PAPER)
    bad[2], bad[7] = 0.03, -0.001  # theta1 theta4 < theta3^2, negative Coulomb friction
    fails = identify.required_failures(
        identify.Result(bad, [0.0] * 9, 1.0, {}, identify.consistency(bad), 100.0)
    )
    assert any("theta1·theta4 > theta3²" in f for f in fails)
    assert any("theta6..theta9 > 0" in f for f in fails)
    # a tiny friction coefficient at zero within two standard errors is a note, not a refusal
    tiny = list(THETA_PAPER)
    tiny[6] = -0.0002
    std = [0.0] * 9
    std[6] = 0.0003
    c = identify.consistency(tiny, std)
    assert c["positive_friction"]["ok"] and "theta7" in c["positive_friction"]["note"]
    std[6] = 0.00005  # significantly negative: refused
    assert not identify.consistency(tiny, std)["positive_friction"]["ok"]
