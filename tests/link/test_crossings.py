"""The round trip split at the device (csrc/backend_link.c, with the
emulated device's clock origin): up (command sent -> the device took it) and
down (-> its answer received) add up to the round trip exactly, and a missed
answer that comes later is put down to the crossing that lost the time: a
command that lay in the line (hold) is "up", an answer that left late
(delay) is "down".  Each wait below is a bound the other way round: the
device holds or delays by 0.8 s, the host gives up on it after 0.3 s."""

from __future__ import annotations

import time

from furuta_rt import config
from furuta_rt.hw import link


def _open(dev, lockstep, timeout=2.0):
    cfg = config.replace(config.default_config(), {"backend.kind": "link"})
    p = link.link_params(cfg, device=dev.link, lockstep=lockstep)
    p.watchdog_us = 1_000_000
    p.max_missed = 1000
    p.lockstep_timeout_s = timeout
    p.clock_origin_ns = int(dev.status()["t0_ns"])
    return link.LinkBackend(p)


def test_up_and_down_add_up_to_the_round_trip(device):
    dev = device()
    be = _open(dev, lockstep=True)  # each read waits for its answer
    try:
        for _ in range(50):
            be.read()
            be.write(0.0)
        be.read()
        s = be.stats()
    finally:
        be.close()
    c = s["crossings"]
    assert s["received"] == 50 and s["missed"] == 0
    rtt = s["round_trip_us"]["mean"]
    assert abs(c["up_us"]["mean"] + c["down_us"]["mean"] - rtt) < 1e-6
    assert 0 < c["up_us"]["mean"] < rtt and 0 < c["down_us"]["mean"] < rtt
    assert c["missed_by"] == {"up": 0, "down": 0}


def _late_answer(be):
    """Command 2 answered (the read waits for it), command 3 missed (the
    read gives up after 0.3 s, the device holds or delays it 0.8 s), then
    reads (no command more, so nothing else is missed) until its late
    answer is in."""
    be.read()
    be.write(0.0)  # command 2 (the handshake's first command is 1)
    be.read()
    assert be.stats()["received"] == 1
    be.write(0.0)  # command 3, held or delayed
    be.read()
    assert be.stats()["missed"] == 1
    end = time.monotonic() + 10
    while be.stats()["late"] == 0 and time.monotonic() < end:
        time.sleep(0.01)
        be.read()
    return be.stats()


def test_a_command_held_in_the_line_is_missed_up(device):
    dev = device("--watchdog-us", "1000000", "--inject", "hold@3:800000")
    be = _open(dev, lockstep=True, timeout=0.3)
    try:
        s = _late_answer(be)  # command 3 lies in the line 0.8 s
    finally:
        be.close()
    assert (
        s["late"] == 1 and s["missed"] == 1 and s["crossings"]["missed_by"] == {"up": 1, "down": 0}
    )


def test_an_answer_that_left_late_is_missed_down(device):
    dev = device("--watchdog-us", "1000000", "--inject", "delay@3:800000")
    be = _open(dev, lockstep=True, timeout=0.3)
    try:
        s = _late_answer(be)  # reply 3 leaves 0.8 s late
    finally:
        be.close()
    assert (
        s["late"] == 1 and s["missed"] == 1 and s["crossings"]["missed_by"] == {"up": 0, "down": 1}
    )
