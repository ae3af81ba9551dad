"""The firmware image itself under emulation: the mps2-an385 port (Cortex-M3,
CMSDK UART, the C plant compiled in for the encoders and motor) in
qemu-system-arm, its UART on a pseudo-terminal, driven end to end through
the real protocol: by hand (wire.py) and by the C host side.  At the lower
rate emulation allows (round trips of milliseconds): protocol and the
device's safety, not timing.  Skips where the ARM toolchain or QEMU is
missing (.ci/run installs both as root)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from typing import Iterator

import pytest
import wire as w

from furuta_rt import config
from furuta_rt.core import CoreError
from furuta_rt.hw import link

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
IMAGE = os.path.join(ROOT, "firmware", "build", "mps2-an385.elf")

pytestmark = pytest.mark.skipif(
    shutil.which("qemu-system-arm") is None or shutil.which("arm-none-eabi-gcc") is None,
    reason="needs qemu-system-arm and gcc-arm-none-eabi (apt-get install qemu-system-arm "
    "gcc-arm-none-eabi libnewlib-arm-none-eabi)",
)


@pytest.fixture(scope="module")
def image() -> str:
    r = subprocess.run(["make", "-s", "-C", os.path.join(ROOT, "firmware"), "qemu"],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return IMAGE


@pytest.fixture
def board(image: str) -> Iterator[str]:
    """A fresh board (QEMU booted from the image); yields its UART's pty."""
    p = subprocess.Popen(
        ["qemu-system-arm", "-M", "mps2-an385", "-nographic", "-monitor", "none",
         "-kernel", image, "-serial", "pty"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        assert p.stdout is not None
        m = re.search(r"(/dev/pts/\d+)", p.stdout.readline())
        assert m, "qemu did not say where its serial port is"
        yield m.group(1)
    finally:
        p.kill()
        p.wait()


def test_image_speaks_the_protocol_and_is_safe(board):
    c = w.Client(board)
    s = c.command(1, 1000, w.ENABLE)  # before the handshake: boot-safe, refused
    assert s is not None and s["state"] == w.BOOT_SAFE and s["applied"] == 0
    assert s["faults"] & w.F_RESET and s["faults"] & w.F_REFUSED
    i = c.hello(watchdog_us=100000)
    assert i["version"] == 1 and i["board"] == "mps2-an385-qemu" and i["cpr"] == (4096, 4096)
    assert i["watchdog_us"] == 100000 and i["output_max"] == 1.0
    s = c.command(2, 30000, w.ENABLE)  # 3 N·m asked: clamped to the board's 1 N·m
    assert s["state"] == w.ARMED and s["applied"] == 10000 and s["faults"] & w.F_CLAMPED
    t0 = s["t_us"]
    for k in range(3, 400):  # the compiled-in plant moves under the torque
        s = c.command(k, 2000, w.ENABLE)
        if s["count"][0] > 20:
            break
    assert s["count"][0] > 20 and s["t_us"] > t0  # the device's clock runs
    time.sleep(0.3)  # no command for 3 watchdogs: the board faults by itself
    s = c.command(500, 2000, w.ENABLE)
    assert s["state"] == w.FAULT and s["applied"] == 0 and s["faults"] & w.F_WATCHDOG
    s = c.command(501, 0, w.CLEAR)
    assert s["state"] == w.IDLE
    c.close()


def test_host_side_against_the_image(board):
    cfg = config.replace(
        config.defaults(),
        {
            "backend.kind": "link",
            "backend.link.watchdog_s": 0.2,
            "backend.link.handshake_timeout_s": 5.0,
        },
    )
    p = link.link_params(cfg, device=board, lockstep=True)
    p.lockstep_timeout_s = 1.0  # emulation answers in milliseconds
    p.watchdog_us = 200000
    be = link.LinkBackend(p)
    try:
        i = be.ident()
        assert i["board"] == "mps2-an385-qemu" and i["protocol"] == 1
        assert i["firmware"] == "1.0.0" and i["arm_limit_rad"] == 1.0
        q0, _ = be.read()
        q = q0
        for _ in range(500):  # the arm turns under a small torque (the plant runs
            q, _ = be.read()  # on the board's clock: how far per command varies)
            if q[0] > q0[0] + 0.01:
                break
            be.write(0.05)
        assert q[0] > q0[0] + 0.01 and be.stats()["device_state"] == "ARMED"
        # the board's own arm limit (1 rad) stops it: a named trip on the host
        with pytest.raises(CoreError):
            for _ in range(5000):
                be.read()
                be.write(0.5)
        assert be.stats()["fault"] == "device_fault"
        assert be.trip_detail() == "link_device_fault"
    finally:
        be.close()
