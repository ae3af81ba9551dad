"""The Sensoray 626 backend against the simulated board: conversions both
ways, wraparound, the zero code, saturation, the lock, each injected fault
as a trip with zero torque, a closed loop that agrees with the sim backend,
the probe, safe-off after a killed daemon, and clear errors."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, ROOT

from furuta_rt import config, params
from furuta_rt.core import CoreError, Loop, lib
from furuta_rt.engine import experiment
from furuta_rt.hw import comedi, s626, simboard

SIMCFG = CONFIGS / "rig" / "s626-simulated.yaml"
GAIN_KT = 2.0 * 0.5  # A/V x N·m/A in s626-simulated.yaml: 1 V is 1 N·m


def load(*sets: str) -> dict:
    return config.load_config(SIMCFG, list(sets))


def board() -> simboard.SimBoard:
    return simboard.SimBoard(simboard.state_path_for("/dev/comedi0"))


def fresh(cfg: dict) -> simboard.SimBoard:
    s626.prepare_simulated(cfg, reset=True)
    return board()


# ---- conversions (pure functions) --------------------------------------------------


def test_torque_to_dac_code():
    p = s626.s626_params(load())
    code = lambda tau: lib.fr_s626_code(p, tau)  # noqa: E731
    assert code(0.0) == 8191  # zero torque is 8191, not comedi_from_phys's 8192
    assert code(-0.0) == 8191 and code(math.nan) == 8191
    assert code(1.0) == 8191 + round(1.0 / GAIN_KT * 8191 / 10)
    assert code(-2.5) == 8191 - round(2.5 / GAIN_KT * 8191 / 10)
    assert code(10.0) == 16382 and code(1e9) == 16382  # never 16383
    assert code(-10.0) == 0 and code(-1e9) == 0
    p.tau_max_nm = 3.0  # saturation happens before the code is computed
    assert code(5.0) == code(3.0) == 8191 + round(3.0 / GAIN_KT * 819.1)


def test_counts_to_angle_and_wrap():
    p = s626.s626_params(
        load("backend.s626.pendulum_at_start=hanging", "backend.s626.encoder_signs=[-1, 1]")
    )
    assert lib.fr_s626_angle(p, 0, 250) == pytest.approx(-math.pi / 2)  # sign -1
    assert lib.fr_s626_angle(p, 0, 3000) == pytest.approx(-6 * math.pi)  # the arm is not wrapped
    assert lib.fr_s626_angle(p, 1, 0) == pytest.approx(math.pi)  # hanging at start
    assert lib.fr_s626_angle(p, 1, 500) == pytest.approx(0.0, abs=1e-12)  # upright
    assert lib.fr_s626_angle(p, 1, 250) == pytest.approx(-math.pi / 2)  # wrapped into (-pi, pi]
    assert lib.fr_s626_angle(p, 1, -250) == pytest.approx(math.pi / 2)


def test_24_bit_unwrap():
    u = lib.fr_s626_unwrap
    assert u(0xFFFFF0, 0x000010) == 0x20
    assert u(0x000010, 0xFFFFF0) == -0x20
    assert u(0x800000, 0x800005) == 5
    assert u(0, 0x7FFFFF) == 0x7FFFFF and u(0, 0x800000) == -0x800000


# ---- the backend on the simulated board -------------------------------------------------


def open_be(cfg):
    return s626.open_backend(cfg)


def test_open_zeroes_preloads_and_locks():
    cfg = load()
    b = fresh(cfg)
    be = open_be(cfg)
    st = b.state()
    assert st.ao_code[0] == 8191 and st.ao_readback[0] == 8191  # zero written at open
    assert st.counter[0] == st.counter[1] == 0x800000  # preloaded, 24 bit
    assert st.lock_pid[1] == os.getpid() and st.lock_pid[5] == os.getpid()
    with pytest.raises(CoreError, match="another process uses the board"):
        open_be(cfg)  # the subdevices are locked
    del be
    import gc

    gc.collect()
    open_be(cfg)  # closing released the lock


def test_write_and_read_through_the_board():
    cfg = load("backend.s626.io=split")
    b = fresh(cfg)
    b.set_virtual_time(True)
    be = open_be(cfg)
    be.write(1.0)
    st = b.state()
    assert st.ao_code[0] == 8191 + 819 and st.tau_nm == pytest.approx(1.0, rel=2e-3)
    b.advance(0.2)  # the arm turns the positive way under positive torque
    q, qt = be.read()
    assert math.isnan(qt[0])  # hardware knows no true position
    x = b.state().x
    delta = 2 * math.pi / 1000
    assert q[0] > 0.05 and abs(q[0] - x[0]) <= delta / 2 + 1e-12
    assert abs(q[1] - x[1]) <= delta / 2 + 1e-12
    be.write(100.0)
    assert b.state().ao_code[0] == 16382  # saturated
    be.safe_off()
    assert b.state().ao_code[0] == 8191 and be.last_tau == 0.0


def test_counter_wraparound_is_unwrapped():
    cfg = load("backend.s626.io=split", "backend.s626.preload=16777200")  # 0xFFFFF0
    b = fresh(cfg)
    b.set_virtual_time(True)
    be = open_be(cfg)
    b.set_plant_state([100 * 2 * math.pi / 1000, 0.0, 0.0, 0.0])  # +100 counts
    q, _ = be.read()
    counts, raw = be.counts()
    assert raw[0] == (0xFFFFF0 + 100) & 0xFFFFFF and raw[0] < 0xFFFFF0  # it wrapped
    assert counts[0] == 100 and q[0] == pytest.approx(100 * 2 * math.pi / 1000)


def ticks_loop(cfg):
    """The hardware path on the simulated board's "ticks" clock: a stepped
    loop over the real backend, deterministic."""
    fresh(cfg)
    be = open_be(cfg)
    return Loop(params.loop_params(cfg), params.safety_params(cfg), be)


TICKS = (
    "backend.simulated.time_base=ticks",
    "safety.heartbeat_timeout_s=0",
    "safety.encoder_stale_s=0.3",
    "reference.omega_rad_s=1.0",
)


@pytest.mark.parametrize(
    "fault, cause",
    [
        ("insn_once", "backend"),
        ("insn_every", "backend"),
        ("dac_dead", "backend"),
        ("stuck", "encoder_stuck"),
        ("stuck_no_model", "encoder_stale"),
        ("glitch", "encoder_jump"),
        ("vanish", "backend"),
    ],
)
def test_each_injected_fault_trips_with_zero_torque(fault, cause):
    # stuck_no_model: the same stuck counter with the model-based check off
    cfg = load(*TICKS, *(["safety.encoder_stuck_rad=0"] if fault == "stuck_no_model" else []))
    loop = ticks_loop(cfg)
    loop.arm()
    r = loop.stepped(500)
    assert loop.state == "ENGAGED" and np.abs(r["tau"]).max() > 0
    b = board()
    if fault == "insn_once":
        b.inject_insn_fail(0)
    elif fault == "insn_every":  # an encoder read fails in every list from now on
        b.inject_insn_fail(2, every_list=True)  # [DAC, pump, enc A, enc B]
    elif fault == "dac_dead":  # the DAC write itself fails, in lists and alone
        b.inject_insn_fail(0, every_list=True)
    elif fault in ("stuck", "stuck_no_model"):
        b.inject_counter_stuck(1)
    elif fault == "glitch":
        b.inject_counter_glitch(0, 200)  # 1.26 rad in one tick
    else:
        b.inject_vanish()
    r = loop.stepped(600)
    assert loop.state == "TRIPPED" and loop.trip_cause == cause
    first = int(np.argmax(r["state"] == lib.FR_STATE_TRIPPED))
    unknown = (r["flags"][first:] & lib.FR_RECF_OUTPUT_UNKNOWN) != 0
    # a board that is gone, or a DAC that refuses every write, cannot be
    # zeroed by software: the records say so (tau NaN, OUTPUT UNKNOWN), and
    # the amplifier's charge pump is what stops the motor (docs/safety.md)
    if fault in ("vanish", "dac_dead"):
        assert unknown.all() and np.isnan(r["tau"][first:]).all()
        assert loop.output_unknown
    else:
        assert not unknown.any() and not loop.output_unknown
        assert (r["tau"][first:] == 0).all()  # zero torque from the tripping tick on
        assert b.state().ao_code[0] == 8191


def test_closed_loop_on_the_board_agrees_with_the_sim_backend():
    """The paper's fast tau_fl experiment through the backend and the
    simulated board (1000 counts/rev, ticks clock) against the same
    experiment on the sim backend at 1000 counts/rev."""
    hw = experiment.free_run(load("backend.simulated.time_base=ticks", "backend.s626.io=split"))
    hw_c = experiment.free_run(load("backend.simulated.time_base=ticks"))
    sim = experiment.free_run(load("backend.kind=sim", "plant.counts_per_rev=1000"))
    assert hw.state == hw_c.state == sim.state == "COMPLETED"
    assert hw.indexes["positions"] == "measured" and sim.indexes["positions"] == "true"
    for k in ("mav_e", "rms_e"):
        assert hw.indexes[k] == pytest.approx(sim.indexes[k], rel=0.03), k
        # one insnlist per tick dates the measurement one period back: still close
        assert hw_c.indexes[k] == pytest.approx(sim.indexes[k], rel=0.05), k
    assert hw.indexes["rms_tau"] == pytest.approx(sim.indexes["rms_tau"], rel=0.15)


def test_hardware_backend_refuses_free_run_on_a_wall_clock():
    cfg = load()
    fresh(cfg)
    loop = Loop(params.loop_params(cfg), params.safety_params(cfg), open_be(cfg))
    with pytest.raises(CoreError, match="free-run"):
        loop.run(10)


@pytest.mark.rt
def test_realtime_run_through_the_board(tmp_path):
    out = tmp_path / "s.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "run",
            "--config",
            str(SIMCFG),
            "--quiet",
            "--set",
            "experiment.duration_s=2",
            "--set",
            "experiment.window_s=[1, 2]",
            "--set",
            "safety.max_consecutive_overruns=0",
            "--summary-json",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode in (0, 3), proc.stderr  # 3: a VM stall tripped it
    s = json.loads(out.read_text())
    assert s["loop"]["ticks"] > 1000 and s["loop"]["ring_drops"] == 0
    assert board().state().ao_code[0] == 8191  # stopped with zero torque


def test_probe_reads_and_never_applies_torque():
    cfg = load()
    b = fresh(cfg)
    b.set_plant_state([0.5, 0.0, 0.0, 0.0])
    lines = []
    s626.probe(cfg, 0.3, lines.append, interval_s=0.1)
    text = "\n".join(lines)
    assert "5 COUNTER" in text and "1 AO" in text
    assert "counts" in text and "deg" in text and "zero torque written" in text
    st = b.state()
    assert st.ao_code[0] == 8191 and st.tau_nm == 0.0


def test_probe_cli(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "hw",
            "probe",
            "--config",
            str(SIMCFG),
            "--seconds",
            "0.3",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "subdevices" in proc.stdout and "pendulum" in proc.stdout


def test_probe_and_safe_off_work_before_the_rig_is_calibrated(tmp_path):
    """The rig config as shipped (every calibration value null) on the
    simulated board: hw probe reads and names what is not set, safe-off
    writes code 8191; the run itself is refused."""
    raw = yaml.safe_load((CONFIGS / "rig" / "s626.yaml").read_text())
    raw["backend"]["s626"]["library"] = "simulated"
    raw["loop"]["require_realtime"] = False
    cfgfile = tmp_path / "uncalibrated.yaml"
    cfgfile.write_text(yaml.safe_dump(raw))
    b = fresh(config.load_config(SIMCFG))

    def leave_output_on():
        with comedi.Comedi() as c:
            c.data_write(1, 0, 12000)
        assert b.state().ao_code[0] == 12000

    leave_output_on()
    base = [sys.executable, "-m", "furuta_rt"]
    probe = subprocess.run(
        base + ["hw", "probe", "--config", str(cfgfile), "--seconds", "0.2"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert probe.returncode == 0, probe.stderr
    assert "not calibrated yet" in probe.stdout and "backend.s626.encoder_signs" in probe.stdout
    assert b.state().ao_code[0] == 8191
    leave_output_on()
    off = subprocess.run(
        base + ["safe-off", "--config", str(cfgfile)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert off.returncode == 0, off.stderr
    assert b.state().ao_code[0] == 8191
    run = subprocess.run(
        base + ["run", "--config", str(cfgfile)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert run.returncode == 2 and "backend.s626.encoder_signs" in run.stderr + run.stdout
    # a board that safe-off had to make from stand-ins is re-made by the next
    # calibrated open, even with backend.simulated.reset: false
    path = simboard.state_path_for("/dev/comedi0")
    os.unlink(path)
    off = subprocess.run(
        base + ["safe-off", "--config", str(cfgfile)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert off.returncode == 0, off.stderr
    assert os.path.exists(path + ".stand-ins")
    calibrated = config.load_config(SIMCFG, ["backend.simulated.reset=false"])
    s626.prepare_simulated(calibrated)
    assert not os.path.exists(path + ".stand-ins")
    assert b.state().ao_code[0] == 8191


def test_missing_library_says_what_to_install():
    cfg = load("backend.s626.library=/nonexistent/libcomedi.so.0")
    with pytest.raises(CoreError, match="libcomedi0"):
        open_be(cfg)


def test_missing_device_says_what_to_check():
    cfg = load(
        f"backend.s626.library={simboard.library_path()}", "backend.s626.device=/dev/comedi7"
    )
    os.environ.pop("FURUTA_SIMBOARD_STATE", None)  # the board derives its file from the name
    with pytest.raises(CoreError, match="s626 kernel module.*iocard"):
        open_be(cfg)


def test_rig_config_requires_every_calibration_value():
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "check",
            "--config",
            str(CONFIGS / "rig" / "s626.yaml"),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert proc.returncode == 2
    for key in s626.REQUIRED:
        assert f"backend.s626.{key}" in proc.stdout
    # and with the values measured it passes
    raw = yaml.safe_load((CONFIGS / "rig" / "s626.yaml").read_text())
    raw["backend"]["s626"].update(
        counts_per_rev=[1000, 1000],
        pendulum_at_start="hanging",
        amp_gain_a_per_v=2.0,
        motor_kt_nm_per_a=0.5,
        tau_max_nm=2.0,
        encoder_signs=[1, -1],
    )
    cfg = config.validate(raw)
    from furuta_rt.engine import checks as validate

    assert [f for f in validate.findings(cfg) if f.level == "error"] == []


def _daemon(tmp_path, extra=()):
    cfgfile = tmp_path / "rig.yaml"
    raw = yaml.safe_load(SIMCFG.read_text())
    # a VM stall of 100+ ms must not trip these tests: they are about the DAC
    raw["safety"].update(
        max_consecutive_overruns=0,
        heartbeat_timeout_s=2.0,
        jump_limit_rad=0.0,
        dq1_limit_rad_s=0.0,
        dq2_limit_rad_s=0.0,
        q2_limit_rad=0.75,
    )
    cfgfile.write_text(yaml.safe_dump(raw))
    proc = subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "daemon", "--config", str(cfgfile)],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    return proc, cfgfile


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "furuta_rt", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )


def _wait_running(cfgfile, proc):
    end = time.monotonic() + 20
    while time.monotonic() < end:
        out = _cli("status", "--json", "--config", str(cfgfile))
        if out.returncode == 0 and json.loads(out.stdout)["state"] == "ENGAGED":
            return
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.1)
    raise AssertionError("the daemon did not reach ENGAGED")


def _wait_ready(cfgfile, proc):
    end = time.monotonic() + 20
    while time.monotonic() < end:
        if _cli("status", "--config", str(cfgfile)).returncode == 0:
            return
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.1)
    raise AssertionError("the daemon did not start")


def _wait_torque(cfgfile):
    """Until the DAC holds a non-zero torque while the daemon runs."""
    end = time.monotonic() + 10
    while time.monotonic() < end:
        if board().state().ao_code[0] != 8191:
            return
        time.sleep(0.01)
    raise AssertionError("no torque on the DAC: " + _cli("status", "--config", str(cfgfile)).stdout)


@pytest.mark.rt
def test_safe_off_zeroes_the_output_a_killed_daemon_left(tmp_path):
    proc, cfgfile = _daemon(tmp_path)
    try:
        _wait_ready(cfgfile, proc)
        assert _cli("arm", "--config", str(cfgfile)).returncode == 0
        _wait_running(cfgfile, proc)
        time.sleep(0.3)
        _wait_torque(cfgfile)
        proc.kill()  # SIGKILL while applying torque
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    b = board()
    left = b.state().ao_code[0]
    assert left != 8191  # nothing zeroes the DAC when the process dies
    out = _cli("safe-off", "--config", str(cfgfile))
    assert out.returncode == 0, out.stderr
    st = b.state()
    assert st.ao_code[0] == 8191 and st.tau_nm == 0.0
    assert st.x != (0.0, 0.0, 0.0, 0.0)  # safe-off did not re-create the board


@pytest.mark.rt
def test_second_sigint_still_writes_zero_torque(tmp_path):
    proc, cfgfile = _daemon(tmp_path)
    try:
        _wait_ready(cfgfile, proc)
        _cli("arm", "--config", str(cfgfile))
        _wait_running(cfgfile, proc)
        _wait_torque(cfgfile)
        proc.send_signal(signal.SIGINT)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) in (0, 130)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert board().state().ao_code[0] == 8191
