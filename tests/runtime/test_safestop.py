"""The safe stop of the commands that write torque outside the daemon
(issue 21, items 1 and 2): ``identify`` and ``hw calibrate`` stop on every
terminating signal with zero torque, nothing written and exit 128 + the
signal's number; they share the daemon's list of signals."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from conftest import CONFIGS, ROOT

from furuta_rt import safestop
from furuta_rt.hw import simboard
from furuta_rt.runtime import daemon

SIMCFG = CONFIGS / "rig" / "s626-simulated.yaml"


def board() -> simboard.SimBoard:
    return simboard.SimBoard(simboard.state_path_for("/dev/comedi0"))


def test_one_list_of_stop_signals():
    assert daemon.STOP_SIGNALS is safestop.STOP_SIGNALS
    assert signal.SIGHUP in safestop.STOP_SIGNALS and signal.SIGKILL not in safestop.STOP_SIGNALS


def test_guard_zeroes_and_raises_then_restores_the_handlers():
    zeroed = []
    before = signal.getsignal(signal.SIGUSR1)
    with pytest.raises(safestop.StopSignal) as e:
        with safestop.torque_guard(lambda: zeroed.append(1)):
            os.kill(os.getpid(), signal.SIGUSR1)
            time.sleep(5)  # the handler raises here
    assert e.value.exit_code == 128 + signal.SIGUSR1 and zeroed == [1]
    assert signal.getsignal(signal.SIGUSR1) == before


def test_guard_check_sees_a_signal_another_handler_took():
    with safestop.torque_guard() as g:
        inner = safestop.StopSignals(lambda s: None)  # as the daemon's loop takes it
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
        finally:
            inner.restore()
        with pytest.raises(safestop.StopSignal):
            g.check()


RT_SETS = [
    "identify.duration_s=8",
    "identify.drop_s=0.5",
    "safety.tau_max_nm=1",
    "safety.max_consecutive_overruns=0",
    "safety.jump_limit_rad=0",
    "safety.heartbeat_timeout_s=2",
]


@pytest.mark.rt
@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP", "SIGINT"])
def test_identify_stops_whole_on_a_signal_in_the_fit_run(tmp_path, name):
    """A signal 3 s into the real-time fit run: zero torque, the validation
    run never starts, no model or JSON written, exit 128 + signal."""
    out, js = tmp_path / "model.yaml", tmp_path / "id.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "identify", "--config", str(SIMCFG),
         *[a for s in RT_SETS for a in ("--set", s)], "--out", str(out), "--json", str(js)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()
        while line and "excitation run (fit)" not in line:
            line = proc.stderr.readline()
        assert line, "identify ended before its fit run"
        time.sleep(3)
        proc.send_signal(getattr(signal, name))
        rc = proc.wait(30)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 128 + getattr(signal, name), err
    assert "excitation run (validation)" not in err
    assert f"stopped by {name}" in err and "Traceback" not in err
    assert not out.exists() and not js.exists()
    st = board().state()
    assert st.tau_nm == 0.0 and st.ao_code[0] == 8191


CAL_CHILD = textwrap.dedent(
    """
    import math, sys
    import click
    from furuta_rt.hw import simboard
    from furuta_rt.cli import main

    def prompt(msg, **kw):
        b = simboard.SimBoard(simboard.state_path_for("/dev/comedi0"))
        x = list(b.state().x)
        if "Turn the arm" in msg:
            x[0] += 2 * math.pi
        elif "Turn the pendulum" in msg:
            x[1] += 2 * math.pi
        b.set_plant_state(x)
        if "apply" in msg:
            print("PULSE", flush=True)
        return ""

    click.prompt = prompt
    main(sys.argv[1:])
    """
)


@pytest.mark.rt
@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1"])
def test_calibrate_killed_mid_pulse_leaves_zero_torque(tmp_path, name):
    out = tmp_path / "rig.yaml"
    sets = [
        "backend.s626.encoder_signs=null",
        "backend.s626.counts_per_rev=null",
        "backend.s626.pendulum_at_start=null",
        "backend.s626.torque_sign=null",
        "calibrate.pulse_s=1",
        "calibrate.pulse_fraction=0.01",
        "calibrate.max_travel_rad=3.2",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-c", CAL_CHILD, "hw", "calibrate", "--config", str(SIMCFG),
         *[a for s in sets for a in ("--set", s)], "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stderr is not None
        line = proc.stdout.readline()
        while line and "PULSE" not in line:
            line = proc.stdout.readline()
        assert line, proc.stderr.read()
        time.sleep(0.3)
        assert board().state().tau_nm != 0.0  # mid-pulse
        proc.send_signal(getattr(signal, name))
        rc = proc.wait(20)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    st = board().state()
    assert st.tau_nm == 0.0 and st.ao_code[0] == 8191, err
    assert rc == 128 + getattr(signal, name), err
    assert f"stopped by {name}" in err and "Traceback" not in err
    assert not out.exists()
