"""The drain thread writes the run log off the supervisor's cycle: a slow
disk delays the log, never the heartbeat; a full hand-off drops and counts."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from furuta_rt import config
from furuta_rt.core import records
from furuta_rt.engine import logs
from furuta_rt.runtime.drain import LogThread
from furuta_rt.runtime.supervisor import State, Supervisor

pytestmark = [pytest.mark.rt]


class StuckWriter:
    """A LogWriter on a disk that takes `delay` s per block, or hangs until released."""

    def __init__(self, path, delay: float = 0.0) -> None:
        self.path = path
        self.delay = delay
        self.release = threading.Event()
        self.blocks: list = []
        self.records_written = 0
        self.closed = False

    def records(self, recs):
        if self.delay:
            time.sleep(self.delay)
        else:
            self.release.wait()
        self.blocks.append(("records", len(recs)))
        self.records_written += len(recs)

    def event(self, kind, wall_time=None, **data):
        self.blocks.append(("event", kind, data))

    def close(self):
        self.closed = True


def test_a_stuck_disk_never_blocks_the_caller_and_drops_are_counted(tmp_path):
    w = StuckWriter(tmp_path / "x")
    log = LogThread(w, max_pending=4)
    t0 = time.monotonic()
    for _ in range(10):
        log.records(records(100))
    log.event("trip", cause="q2_limit")
    assert time.monotonic() - t0 < 0.5  # nothing waited on the disk
    assert log.dropped_blocks >= 5 and log.dropped_records >= 500
    w.release.set()
    assert log.close(timeout_s=10)
    assert w.closed
    assert w.blocks[-1][:2] == ("event", "log_dropped")  # the loss is on record
    assert w.blocks[-1][2]["blocks"] == log.dropped_blocks
    assert ("event", "trip", {"cause": "q2_limit"}) in w.blocks  # events are never dropped


def test_order_is_kept_and_a_write_error_is_reported(tmp_path):
    w = logs.LogWriter(tmp_path / "run.frlog", logs.header(config.defaults()))
    log = LogThread(w)
    r = records(5)
    r["tick"] = np.arange(5)
    log.event("start")
    log.records(r)
    log.event("stop")
    assert log.close()
    run = logs.read_run(tmp_path / "run.frlog")
    assert [e["event"] for e in run.events] == ["start", "stop"]
    assert run.records["tick"].tolist() == [0, 1, 2, 3, 4]
    assert log.error is None


def test_a_slow_disk_does_not_trip_the_heartbeat(monkeypatch):
    """Each block takes 0.4 s to write and the heartbeat times out after
    0.3 s: the supervisor keeps its cycle, the loop keeps running."""
    real = logs.LogWriter.records

    def slow(self, recs):
        time.sleep(0.4)
        real(self, recs)

    monkeypatch.setattr(logs.LogWriter, "records", slow)
    raw = {
        "loop": {"require_realtime": False, "ring_capacity": 16384},
        "safety": {
            "max_consecutive_overruns": 0,
            "heartbeat_timeout_s": 0.3,
            "jump_limit_rad": 0.0,
            "dq1_limit_rad_s": 0.0,
            "dq2_limit_rad_s": 0.0,
        },
        "arming": {"catch_hold_s": 0.05},
        "log": {"flush_interval_s": 0.2},
    }
    sup = Supervisor(config.validate(raw))
    sup.start()
    try:
        sup.arm()
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            sup.cycle()
            time.sleep(0.01)
        assert sup.state == State.ENGAGED and sup.loop.trip_cause == "none"
        assert sup.status()["log_pending_blocks"] > 0  # the disk is behind
    finally:
        sup.stop()
    run = logs.read_run(sup.log_path)
    assert run.complete and len(run.records) == sup.log.records_written > 1500


def test_a_block_the_disk_refuses_leaves_the_file_readable(tmp_path, monkeypatch):
    """A full disk mid-block: the part written is cut off again, the block
    is counted as refused, and the blocks after it read back."""
    import os as _os

    w = logs.LogWriter(tmp_path / "run.frlog", logs.header(config.defaults()))
    log = LogThread(w)
    real_write = _os.write
    calls = {"n": 0}

    def full_disk_once(fd, data):
        calls["n"] += 1
        if calls["n"] == 2:  # the second block: half of it, then ENOSPC
            real_write(fd, bytes(data[: len(data) // 2]))
            raise OSError(28, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(logs.os, "write", full_disk_once)
    a, b, c = records(3), records(4), records(5)
    for i, r in enumerate((a, b, c)):
        r["tick"] = i
        log.records(r)
    log.event("stop")
    assert log.close()
    run = logs.read_run(tmp_path / "run.frlog")
    assert run.truncated_at is None and run.records["tick"].tolist() == [0] * 3 + [2] * 5
    assert log.failed_blocks == 1 and "No space left" in log.error
    assert [e["event"] for e in run.events] == ["stop", "log_dropped"]
    assert run.events[-1]["refused_by_disk"] == 1
