"""A host that dies or stops leaves zero drive: the device's own watchdog,
not the host, drops the output and the amplifier enable.  The host here is
`furuta-rt run` on the real path (RT thread, link backend), killed with
SIGKILL or stopped with SIGSTOP while the device drives; 20 tries with their
latencies are in tools/bench_link.py."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
from wire import wait_for

from furuta_rt.hw import link

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def start_host(dev: link.EmulatedDevice, duration: float = 30.0) -> subprocess.Popen:
    cfg = os.path.join(ROOT, "configs", "rig", "link-emulated.yaml")
    return subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "run", "--config", cfg, "--quiet",
         "--duration", str(duration),
         "--set", "backend.link.emulated.enabled=false",
         "--set", f"backend.link.device={dev.link}",
         "--set", "loop.require_realtime=false"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip


def kill_while_driving(dev: link.EmulatedDevice, sig: int) -> dict:
    host = start_host(dev)
    try:
        # armed and driving (the controller's torque is rarely exactly 0)
        assert wait_for(lambda: dev.status()["state_name"] == "ARMED", 30.0), dev.log()
        host.send_signal(sig)
        assert wait_for(lambda: dev.status()["state_name"] == "FAULT", 5.0)
        return dev.status()
    finally:
        host.kill()
        host.wait()


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_dead_host_leaves_zero_drive(device, sig):
    dev = device("--x0", "0,0,0,0", "--zero", "0,0")
    st = kill_while_driving(dev, sig)
    assert st["enable"] == 0 and st["output"] == 0.0
    assert st["latched"] & 1 and st["n_watchdog"] == 1  # its watchdog, nothing else
    assert st["watchdog_us"] == 20000  # configs/rig/link-emulated.yaml's
