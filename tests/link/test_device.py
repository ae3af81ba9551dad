"""The device's own safety, against the host port (firmware/ports/host),
spoken to by hand (wire.py, an independent implementation of the protocol):
zero output and enable off on boot until armed, after the watchdog, on a
reset, on its own limits; the clamp; the handshake's values."""

from __future__ import annotations

import math

import pytest
import wire as w


def test_crc_is_ccitt_false():
    assert w.crc16(b"123456789") == 0x29B1  # the catalogue's check value


def test_boot_safe_until_hello_and_enable(device):
    # the ticks time base: the device's clock (and so its 5 ms watchdog) moves
    # with the commands, not with how fast a loaded host sends them
    d = device("--time-base", "ticks")
    c = w.Client(d.link)
    st = d.status()
    assert st["state_name"] == "BOOT_SAFE" and st["enable"] == 0 and st["output"] == 0.0
    s = c.command(1, 5000, w.ENABLE)  # before any HELLO: refused
    assert s["state"] == w.BOOT_SAFE and s["applied"] == 0 and s["faults"] & w.F_REFUSED
    assert s["faults"] & w.F_RESET
    assert d.status()["enable"] == 0
    i = c.hello()
    assert i["version"] == 1 and i["board"] == "furuta-dev-host" and i["cpr"] == (4096, 4096)
    assert i["watchdog_us"] == 5000 and math.isclose(i["lsb"], 1e-4, rel_tol=1e-6)
    s = c.command(2, 0, 0)  # a session, not armed: zero, enable off
    assert s["state"] == w.IDLE and d.status()["enable"] == 0
    s = c.command(3, 5000, w.ENABLE)
    assert s["state"] == w.ARMED and s["applied"] == 5000
    st = d.status()
    assert st["enable"] == 1 and math.isclose(st["output"], 0.5, rel_tol=1e-6)
    s = c.command(4, 0, 0)  # w.ENABLE off: disarmed at once
    assert s["state"] == w.IDLE and d.status()["enable"] == 0
    c.close()


def test_output_clamped_to_device_limit(device):
    d = device("--output-max", "0.3")
    c = w.Client(d.link)
    c.hello()
    s = c.command(1, 20000, w.ENABLE)  # 2 N·m asked, 0.3 allowed
    assert s["applied"] == 3000 and s["faults"] & w.F_CLAMPED
    s = c.command(2, -32767, w.ENABLE)
    assert s["applied"] == -3000
    assert math.isclose(d.status()["output"], -0.3, rel_tol=1e-6)
    c.close()


@pytest.mark.parametrize("watchdog_us", [0, 20000])
def test_watchdog_zeroes_output(device, watchdog_us):
    d = device()
    c = w.Client(d.link)
    i = c.hello(watchdog_us)
    assert i["watchdog_us"] == (watchdog_us or 5000)  # configurable, default 5 periods
    s = c.command(1, 1000, w.ENABLE)
    assert s["state"] == w.ARMED and d.status()["enable"] == 1
    # no command any more: the device faults by itself
    assert w.wait_for(lambda: d.status()["state_name"] == "FAULT")
    st = d.status()
    assert st["enable"] == 0 and st["output"] == 0.0 and st["latched"] & w.F_WATCHDOG
    # its own clock: the last command lies more than the watchdog before the fault
    assert st["n_watchdog"] == 1
    # latched: w.ENABLE is refused until a w.CLEAR with w.ENABLE off
    s = c.command(2, 1000, w.ENABLE)
    assert s["state"] == w.FAULT and s["applied"] == 0 and s["faults"] & w.F_REFUSED
    s = c.command(3, 0, w.CLEAR)
    assert s["state"] == w.IDLE
    s = c.command(4, 1000, w.ENABLE)
    assert s["state"] == w.ARMED
    c.close()


def test_arm_limit_faults(device):
    # on the ticks time base every command is one period of the plant: the arm
    # reaches the limit after a fixed number of commands, however loaded the host
    d = device("--arm-limit", "0.2", "--plant-tau-max", "1.0", "--time-base", "ticks")
    c = w.Client(d.link)
    c.hello(watchdog_us=200000)
    tick = 0
    s = None
    for tick in range(1, 5000):  # push the arm until the device stops it
        s = c.command(tick, 3000, w.ENABLE)
        if s["state"] != w.ARMED:
            break
    assert s is not None and s["state"] == w.FAULT and s["faults"] & w.F_ARM_LIMIT
    assert s["applied"] == 0
    st = d.status()
    assert st["enable"] == 0 and st["output"] == 0.0 and abs(st["x"][0]) > 0.2
    c.close()


def test_reset_boots_safe(device):
    d = device("--inject", "reset@3")
    c = w.Client(d.link)
    c.hello()
    assert c.command(1, 1000, w.ENABLE)["state"] == w.ARMED
    assert c.command(2, 1000, w.ENABLE)["state"] == w.ARMED
    c.send(w.cmd(c.next_seq(), 3, 1000, w.ENABLE))  # lost: the device reboots
    assert c.recv(w.SAMPLE, timeout=0.3) is None
    assert d.status()["state_name"] == "BOOT_SAFE" and d.status()["enable"] == 0
    s = c.command(4, 1000, w.ENABLE)  # enable refused until a new HELLO
    assert s["state"] == w.BOOT_SAFE and s["applied"] == 0 and s["faults"] & w.F_RESET
    assert s["faults"] & w.F_REFUSED and d.status()["enable"] == 0
    c.close()


def test_freeze_beyond_hardware_watchdog_resets(device):
    d = device("--inject", "freeze@2:300", "--iwdg-ms", "50")
    c = w.Client(d.link)
    c.hello(watchdog_us=100000)
    assert c.command(1, 1000, w.ENABLE)["state"] == w.ARMED
    c.send(w.cmd(c.next_seq(), 2, 1000, w.ENABLE))  # hangs the firmware
    assert c.recv(w.SAMPLE, timeout=0.5) is None
    assert w.wait_for(lambda: d.status()["state_name"] == "BOOT_SAFE")
    assert d.status()["enable"] == 0
    c.close()


def test_lost_command_is_a_sequence_gap(device):
    d = device("--inject", "cmdloss@2")
    c = w.Client(d.link)
    c.hello()
    c.command(1, 0, 0)
    c.send(w.cmd(c.next_seq(), 2, 0, 0))
    assert c.recv(w.SAMPLE, timeout=0.3) is None  # never arrived
    s = c.command(3, 0, 0)
    assert s["faults"] & w.F_SEQ_GAP
    c.close()


def test_unplugged_device_is_off(device):
    d = device("--inject", "unplug@2")
    c = w.Client(d.link)
    c.hello()
    assert c.command(1, 1000, w.ENABLE)["state"] == w.ARMED
    c.send(w.cmd(c.next_seq(), 2, 1000, w.ENABLE))
    assert c.recv(w.SAMPLE, timeout=0.5) is None
    st = d.status()
    assert st["unplugged"] == 1 and st["enable"] == 0 and st["output"] == 0.0
    c.close()
