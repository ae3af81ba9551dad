"""The charge pump (issue #10, item 4): software cannot zero a DAC when the
process stalls, dies by SIGKILL or the device vanishes, so the RT thread
toggles a digital output in every tick's instruction list and the
amplifier is enabled only while the toggling lasts.  The simulated board
models that enable; these tests show that a SIGKILL and a stall leave zero
torque at the motor with no software help."""

from __future__ import annotations

import os
import signal
import time

import pytest
import yaml
from conftest import CONFIGS
from test_s626 import _daemon, _wait_ready, _wait_running, _wait_torque, board

from furuta_rt import config
from furuta_rt.core import CoreError
from furuta_rt.hw import comedi, s626, simboard

SIMCFG = CONFIGS / "rig" / "s626-simulated.yaml"
ONE_NM = 8191 + 819  # 1 V: 1 N·m with gain 1 A/V and Kt 1 N·m/A


def gated_board(tmp_path, enable=(2, 0), name="board"):
    path = tmp_path / name
    b = simboard.SimBoard.create(
        path,
        amp_gain_a_per_v=1.0,
        kt_nm_per_a=1.0,
        virtual_time=True,
        enable=enable,
        enable_drop_s=0.02,
    )
    os.environ["FURUTA_SIMBOARD_STATE"] = str(path)
    return b, comedi.Comedi("/dev/comedi0")


def test_the_simulated_amplifier_needs_the_pump(tmp_path):
    b, c = gated_board(tmp_path)
    ref, rc = gated_board(tmp_path, enable=None, name="ungated")  # the same, no enable input
    c.data_write(1, 0, ONE_NM)
    rc.data_write(1, 0, ONE_NM)
    st = b.state()
    assert st.ao_code[0] == ONE_NM and not st.amp_enabled and st.tau_nm == 0.0  # no edge yet
    rc.data_write(1, 0, 8191)  # so the reference stays put while the pump has not started
    rc.data_write(1, 0, ONE_NM)
    for i in range(10):  # toggled every millisecond
        c.data_write(2, 0, (i + 1) & 1)
        b.advance(0.001)
        ref.advance(0.001)
        assert b.state().amp_enabled
    assert b.state().tau_nm == pytest.approx(1.0, rel=1e-3)
    b.advance(0.018)  # the last edge was at 9 ms: 19 ms ago, within the drop time
    ref.advance(0.018)
    assert b.state().amp_enabled
    b.advance(0.002)  # past 29 ms: the pump stopped, the motor has no torque
    st = b.state()
    assert not st.amp_enabled and st.tau_nm == 0.0 and st.ao_code[0] == ONE_NM
    # exactly as if the DAC had been zeroed at the drop (29 ms), whatever it holds
    ref.advance(0.001)
    rc.data_write(1, 0, 8191)
    ref.advance(0.001)
    b.advance(0.5)
    ref.advance(0.5)
    assert b.state().x == pytest.approx(ref.state().x, abs=1e-12)
    assert b.state().x != (0.0, 0.0, 0.0, 0.0)
    c.close()
    rc.close()


def test_without_an_enable_input_the_amplifier_is_always_on(tmp_path):
    b, c = gated_board(tmp_path, enable=None)
    c.data_write(1, 0, ONE_NM)
    b.advance(1.0)
    st = b.state()
    assert st.amp_enabled and st.tau_nm == pytest.approx(1.0, rel=1e-3)
    c.close()


def test_the_backend_toggles_the_pump_every_write_and_stops_it_on_safe_off():
    cfg = config.load_config(SIMCFG, ["backend.simulated.time_base=ticks"])
    assert cfg.backend.s626.charge_pump.enabled  # the shipped rig config uses it
    s626.prepare_simulated(cfg, reset=True)
    be = s626.S626Backend(s626.s626_params(cfg))
    b = board()
    assert b.state().dio_state[0] & 1 == 0 and not b.state().amp_enabled
    bits = []
    for _ in range(6):
        be.write(0.5)
        bits.append(b.state().dio_state[0] & 1)
    assert bits == [1, 0, 1, 0, 1, 0]  # one edge per tick's write list
    assert b.state().amp_enabled and b.state().tau_nm == pytest.approx(0.5, rel=1e-2)
    be.write(0.5)
    be.safe_off()
    st = b.state()
    assert st.dio_state[0] & 1 == 0 and st.ao_code[0] == 8191
    assert b.state().lock_pid[2] != 0  # nobody else can toggle it while we run


def test_a_pump_channel_that_is_not_digital_io_is_refused():
    s626.prepare_simulated(config.load_config(SIMCFG, []), reset=True)
    cfg = config.load_config(SIMCFG, ["backend.s626.charge_pump.subdevice=5"])
    with pytest.raises(CoreError, match="digital I/O channel 0 on subdevice 5"):
        s626.S626Backend(s626.s626_params(cfg))


def _engaged_daemon(tmp_path):
    proc, cfgfile = _daemon(tmp_path)
    _wait_ready(cfgfile, proc)
    from test_s626 import _cli

    assert _cli("arm", "--config", str(cfgfile)).returncode == 0
    _wait_running(cfgfile, proc)
    _wait_torque(cfgfile)
    return proc, cfgfile


def _wait_disabled(timeout: float = 2.0) -> simboard.BoardState:
    end = time.monotonic() + timeout
    st = board().state()
    while st.amp_enabled and time.monotonic() < end:
        time.sleep(0.005)
        st = board().state()
    return st


@pytest.mark.rt
def test_sigkill_leaves_zero_torque_at_the_motor(tmp_path):
    proc, cfgfile = _engaged_daemon(tmp_path)
    try:
        assert board().state().amp_enabled
        t0 = time.monotonic()
        proc.kill()
        proc.wait(10)
        st = _wait_disabled()
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    drop = yaml.safe_load(SIMCFG.read_text())["backend"]["simulated"]["amp_enable_drop_s"]
    assert st.ao_code[0] != 8191  # the DAC still holds torque: nothing zeroed it...
    assert not st.amp_enabled and st.tau_nm == 0.0  # ...but the motor gets none
    assert took < drop + 0.5


@pytest.mark.rt
def test_a_stalled_process_leaves_zero_torque_at_the_motor(tmp_path):
    proc, cfgfile = _engaged_daemon(tmp_path)
    try:
        proc.send_signal(signal.SIGSTOP)  # the whole process stalls, RT thread too
        time.sleep(0.2)
        st = _wait_disabled()
        assert st.ao_code[0] != 8191 and not st.amp_enabled and st.tau_nm == 0.0
        proc.send_signal(signal.SIGCONT)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    st = board().state()
    assert st.ao_code[0] == 8191 and st.dio_state[0] & 1 == 0  # stopped: zero, pump off


def test_check_warns_when_real_hardware_has_no_charge_pump():
    rig = CONFIGS / "rig" / "s626.yaml"
    assert config.load_config(rig, []).backend.s626.charge_pump.enabled
    paths = [f.path for f in s626.findings(config.load_config(rig, []))]
    assert "backend.s626.charge_pump.enabled" not in paths
    off = s626.findings(config.load_config(rig, ["backend.s626.charge_pump.enabled=false"]))
    warn = [f for f in off if f.path == "backend.s626.charge_pump.enabled"]
    assert warn and warn[0].level == "warning" and "stalls or dies" in warn[0].allowed
