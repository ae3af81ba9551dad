"""The host side (csrc/backend_link.c) against the host port: the
handshake's refusals, every link fault counted and tripped by name, and the
device's output zero after each (its own status, not the host's word)."""

from __future__ import annotations

import os
import pty
import threading
import time
import tty

import pytest
from wire import IDENT, frame, wait_for

from furuta_rt import config
from furuta_rt.core import CoreError
from furuta_rt.hw import link


def cfg_for(**link_over):
    changes = {"backend.kind": "link", **{f"backend.link.{k}": v for k, v in link_over.items()}}
    return config.replace(config.defaults(), changes)


def open_on(dev, lockstep=True, timeout=0.2, **over):
    p = link.link_params(cfg_for(**over), device=dev.link, lockstep=lockstep)
    p.lockstep_timeout_s = timeout
    return link.LinkBackend(p)


def ticks(be, n, tau=0.01):
    """n ticks by hand (read, then write): False at the first failed read."""
    for _ in range(n):
        try:
            be.read()
        except CoreError:
            return False
        be.write(tau)
    return True


def test_handshake_ident_and_first_sample(device):
    d = device("--counts-per-rev", "2000", "--output-max", "1.5")
    be = open_on(d)
    i = be.ident()
    assert i["protocol"] == 1 and i["firmware"] == "1.0.0" and i["counts_per_rev"] == [2000] * 2
    assert i["output_max_nm"] == 1.5 and i["watchdog_s"] == pytest.approx(0.5)  # lockstep
    q, qt = be.read()
    assert q == [0.0, pytest.approx(3.141592653589793)]  # hanging at open
    assert ticks(be, 50)
    be.read()  # the answer to the 50th command
    st = be.stats()
    assert st["sent"] == 50 and st["received"] == 50 and st["missed"] == 0
    assert st["round_trip_us"]["n"] == 50 and st["round_trip_us"]["min"] > 0
    assert d.status()["state_name"] == "ARMED"
    be.close()
    assert wait_for(lambda: d.status()["enable"] == 0)  # safe-off: enable dropped at once


def test_counts_mismatch_refused(device):
    d = device("--counts-per-rev", "2000")
    with pytest.raises(CoreError, match="counts 2000 per revolution.*config says 4096"):
        open_on(d, counts_per_rev=[4096, 4096])


@pytest.mark.parametrize(
    "inject, message",
    [
        ("badversion", "speaks link protocol version 99; this host speaks version 1"),
        ("noident", "did not answer the handshake within 200 ms"),
        ("slowident:600", "did not answer the handshake within 200 ms"),
    ],
)
def test_bad_devices_refused(device, inject, message):
    d = device("--inject", inject)
    with pytest.raises(CoreError, match=message):
        open_on(d, handshake_timeout_s=0.2)
    assert d.status()["enable"] == 0


def fake_device(answer: bytes):
    """A pty whose other end answers the first bytes it gets with `answer`."""
    master, slave = pty.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    path = os.ttyname(slave)

    def serve():
        try:
            os.read(master, 64)
            os.write(master, answer)
            time.sleep(0.5)
        finally:
            os.close(master)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    return path, slave, th


@pytest.mark.parametrize(
    "answer, message",
    [
        (bytes(range(256)) * 2, "did not answer the handshake.*not in a frame"),
        (frame(IDENT, 0, b"\x01" * 10), "identity of 10 bytes.*refused"),
    ],
)
def test_garbage_refused(answer, message):
    path, slave, th = fake_device(answer)
    p = link.link_params(cfg_for(handshake_timeout_s=0.2), device=path)
    with pytest.raises(CoreError, match=message):
        link.LinkBackend(p)
    os.close(slave)
    th.join()


FAULTS = [
    # injection, link settings, the fault's name
    ("corrupt@5x4", {"max_crc_errors": 3, "max_missed": 10}, "crc"),
    ("drop@5x5", {"max_missed": 3, "max_seq_gaps": 100}, "missed_frames"),
    ("stale@5x5", {"max_stale": 3}, "stale_clock"),
    ("reset@5", {}, "device_reset"),
    ("unplug@5", {}, "device_gone"),
    ("drop@5x1", {"max_missed": 5, "max_seq_gaps": 0}, "sequence_gap"),
    ("garbage@5", {"max_crc_errors": 0, "max_missed": 100}, None),  # junk bytes: counted only
]


@pytest.mark.parametrize("inject, over, name", FAULTS)
def test_link_faults_trip_by_name(device, inject, over, name):
    d = device("--inject", inject)
    be = open_on(d, timeout=0.05, **over)
    ok = ticks(be, 20)
    st = be.stats()
    if name is None:
        assert ok and st["fault"] == "none" and st["junk_bytes"] >= 64
        be.close()
        return
    assert not ok and st["fault"] == name
    assert be.trip_detail() == f"link_{name}"
    # the device's drive is off: by the host's zero command, its watchdog, or it is gone
    be.close()
    assert wait_for(lambda: d.status()["enable"] == 0 and d.status()["output"] == 0.0)


def test_below_the_bounds_nothing_trips(device):
    d = device("--inject", "corrupt@5", "--inject", "drop@9", "--inject", "reorder@12")
    be = open_on(d, timeout=0.05, max_missed=3, max_crc_errors=3, max_seq_gaps=3)
    assert ticks(be, 30)
    st = be.stats()
    # the corrupted frame is counted; it may count twice: the parser resyncs
    # at the next sync byte, and one inside the bad frame (its timestamp or
    # counts: the device's clock, so not the same in every run) starts a
    # false frame whose CRC fails too (fresh clone, seed 606817: 2)
    assert st["fault"] == "none" and 1 <= st["crc_errors"] <= 3 and st["missed"] >= 2
    be.close()


def test_device_fault_trips_and_no_torque_after(device):
    d = device("--arm-limit", "0.05")
    be = open_on(d)
    assert not ticks(be, 3000, tau=0.3)  # the device's own arm limit stops it
    assert be.stats()["fault"] == "device_fault"
    st = d.status()
    assert st["state_name"] == "FAULT" and st["enable"] == 0 and st["latched"] & 2
    be.write(0.5)  # a latched link sends no enable, whatever is asked
    assert be.last_tau == 0.0
    be.close()
