"""The link's round trip in the loop's I/O histogram (fr_stats io_log, the
summary's timing.io_round_trip_us): every answered tick's round trip (command
sent -> answer received, as the link measures it) is counted there, a missed
answer is not (it is counted missed), and the records' io_ns are the same
values.  On the device's ticks time base, stepped: deterministic."""

from __future__ import annotations

import os

import numpy as np

from furuta_rt.config import schema
from furuta_rt.engine import experiment
from furuta_rt.hw import link
from furuta_rt.runtime import timing

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _cfg():
    return schema.load_config(os.path.join(ROOT, "configs", "rig", "link-emulated.yaml"))


def test_the_round_trip_of_every_answered_tick_is_in_the_io_histogram(device):
    cfg = _cfg()
    # the replies to commands 40 and 41 are lost on the wire: two missed
    dev = device("--time-base", "ticks", "--watchdog-us", "500000", "--inject", "drop@40x2")
    p = link.link_params(cfg, device=dev.link, lockstep=True)
    p.lockstep_timeout_s = 0.05  # a lost reply is missed after this
    be = link.LinkBackend(p)
    try:
        loop = experiment.build_loop(cfg, be)
        n = 120
        recs = loop.stepped(n)
        st, lk = loop.stats(), be.stats()
    finally:
        be.close()
    assert lk["missed"] >= 2 and lk["sent"] == n
    answered = recs["io_ns"] > 0
    # the first tick answers no command; each missed one has io_ns -1
    assert int(answered.sum()) == lk["received"] == n - 1 - lk["missed"]
    assert int((recs["io_ns"] == -1).sum()) == lk["missed"]
    assert st["io_count"] == lk["received"]
    assert st["io_max_ns"] == int(recs["io_ns"][answered].max())
    hist = np.asarray(st["log_hist"]["io_log"], dtype=np.int64)
    assert int(hist.sum()) == st["io_count"]
    # each bucket holds exactly the records' round trips that fall in it
    want = np.bincount(timing.bucket_of(recs["io_ns"][answered]), minlength=len(hist))
    assert np.array_equal(hist, want[: len(hist)])
    t = timing.from_stats(st)
    assert t["io_round_trip_us"]["max"] == st["io_max_ns"] / 1e3
    # a log without the loop's histograms gets the same from its records
    r = timing.from_records(recs)["io_round_trip_us"]
    assert (
        r["counts"] == t["io_round_trip_us"]["counts"] and r["max"] == t["io_round_trip_us"]["max"]
    )
    # the worst values (in ties the two may list other ticks)
    assert sorted(w[1] for w in r["worst"]) == sorted(w[1] for w in t["io_round_trip_us"]["worst"])
