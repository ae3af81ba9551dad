"""Timing you can see (issue 26, item 2): the C tick counts wake latency,
compute time and the backend's I/O time into log-spaced histograms in the
loop's statistics and keeps the worst ticks; checked against an independent
numpy oracle (tests/oracle/nptiming.py) on the stepped clock, where the
latency and compute time of every tick are given."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS
from oracle import nptiming

from furuta_rt import config, params
from furuta_rt.core import Loop, lib
from furuta_rt.engine import experiment
from furuta_rt.hw import s626
from furuta_rt.runtime import timing

PAPER = CONFIGS / "paper" / "fl-slow.yaml"


def stepped_loop() -> Loop:
    cfg = config.load_config(PAPER, ["safety.heartbeat_timeout_s=0"])
    return experiment.build_loop(cfg)


def test_the_edges_are_four_per_octave_from_1024_ns():
    e = timing.EDGES_NS
    assert len(e) == lib.FR_LOGH_BUCKETS + 1 == nptiming.N + 1
    assert list(e[:6]) == [0, 1024, 1280, 1536, 1792, 2048]
    ratios = e[2:] / e[1:-1]
    assert ratios.max() <= 1.25 + 1e-12 and ratios.min() > 1.0


def test_c_histograms_and_worst_ticks_equal_the_oracle(rng):
    n = 3000
    # latencies from 0 to 50 ms, log-uniform, with exact bucket edges mixed in
    lat = np.exp(rng.uniform(0, np.log(5e7), n)).astype(np.int64)
    lat[:40] = np.repeat(timing.EDGES_NS[1:11], 4) + np.tile([-1, 0, 1, 0], 10)
    comp = rng.integers(0, 40_000, n)
    loop = stepped_loop()
    recs = loop.stepped(n, wake_late_ns=lat.tolist(), compute_ns=comp.tolist())
    st = loop.stats()
    # the records hold what was given (latencies past a period skip periods,
    # and the stepped clock records them as given)
    assert (recs["wake_latency_ns"] == lat).all() and (recs["compute_ns"] == comp).all()
    assert (st["log_hist"]["lat_log"] == nptiming.histogram(lat)).all()
    assert (st["log_hist"]["comp_log"] == nptiming.histogram(comp)).all()
    assert st["worst"]["worst_lat"] == nptiming.worst(recs["tick"], lat)
    assert st["worst"]["worst_comp"] == nptiming.worst(recs["tick"], comp)
    # the sim backend has no real I/O: nothing timed
    assert st["io_count"] == 0 and not st["log_hist"]["io_log"].any()
    t = timing.from_stats(st)
    assert set(t) == {"wake_latency_us", "compute_us"}
    h = t["wake_latency_us"]
    assert sum(h["counts"]) == n and len(h["edges"]) == len(h["counts"]) + 1
    assert h["max"] == lat.max() / 1e3
    # the percentiles are upper bounds within one bucket (<= 25 % above)
    for q, key in ((50, "p50"), (99, "p99")):
        exact = np.percentile(lat / 1e3, q, method="higher")
        assert exact <= h[key] <= max(exact * 1.25, 1.024), (key, exact, h[key])
    # and the numpy path (a log without the loop's histograms) agrees with C
    r = timing.from_records(recs)
    assert r["wake_latency_us"]["counts"] == h["counts"]
    assert r["compute_us"]["counts"] == t["compute_us"]["counts"]


def test_the_sensoray_backend_times_its_io():
    """The simulated Sensoray board goes through the s626 backend's real
    comedilib calls: its read and write are timed, one value per tick."""
    cfg = config.load_config(
        CONFIGS / "rig" / "s626-simulated.yaml",
        ["backend.simulated.time_base=ticks", "safety.heartbeat_timeout_s=0"],
    )
    s626.prepare_simulated(cfg, reset=True)
    be = s626.S626Backend(s626.s626_params(cfg))
    loop = Loop(params.loop_params(cfg), params.safety_params(cfg), be)
    loop.run(500)
    st = loop.stats()
    assert st["io_count"] == 500 and int(st["log_hist"]["io_log"].sum()) == 500
    t = timing.from_stats(st)
    io = t["io_round_trip_us"]
    assert sum(io["counts"]) == 500 and 0 < io["p50"] <= io["p99"] <= io["max"]
    assert len(io["worst"]) == lib.FR_WORST_TICKS
    assert io["worst"][0][1] == pytest.approx(io["max"])
