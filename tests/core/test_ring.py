"""The SPSC log ring: wraparound, drop counting, a reader in another process."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from furuta_rt.core import RECORD_DTYPE, Ring, records


def rec(i: int) -> np.ndarray:
    r = records(1)
    r["tick"] = i
    r["t"] = i * 1e-3
    r["tau"] = -float(i)
    return r


def test_header_is_self_describing():
    """What another process finds in the segment (layout in csrc/ring.h)."""
    name = f"/furuta-rt-test-hdr-{os.getpid()}"
    ring = Ring.create(8, name)
    try:
        ring.push(rec(1))
        ring.push(rec(2))
        ring.drain(1)
        with open(f"/dev/shm{name}", "rb") as f:
            raw = f.read()
        magic, version, size, cap = np.frombuffer(raw[:16], dtype="<u4")
        data_offset = int(np.frombuffer(raw[16:24], dtype="<u8")[0])
        w, r, d = (int(np.frombuffer(raw[o : o + 8], dtype="<u8")[0]) for o in (64, 128, 192))
        assert magic == 0x474E5246 and version == 1
        assert size == RECORD_DTYPE.itemsize and cap == 8 and data_offset == 256
        assert (w, r, d) == (2, 1, 0)
        assert len(raw) == 256 + 8 * RECORD_DTYPE.itemsize
        first = np.frombuffer(raw[256 : 256 + RECORD_DTYPE.itemsize], dtype=RECORD_DTYPE)
        assert first["tick"][0] == 1
    finally:
        ring.unlink()


def test_wraparound_keeps_order():
    ring = Ring.create(8)
    got = []
    for i in range(50):
        assert ring.push(rec(i))
        if i % 3 == 2:
            got.extend(ring.drain()["tick"].tolist())
    got.extend(ring.drain()["tick"].tolist())
    assert got == list(range(50))
    assert ring.drops == 0 and ring.write_count == 50 == ring.read_count


def test_full_ring_drops_and_counts():
    ring = Ring.create(8)
    pushed = [ring.push(rec(i)) for i in range(12)]
    assert pushed == [True] * 8 + [False] * 4
    assert ring.drops == 4
    out = ring.drain()
    assert out["tick"].tolist() == list(range(8))  # the oldest are kept
    assert out["tau"].tolist() == [-float(i) for i in range(8)]
    assert ring.push(rec(99))  # room again
    assert ring.drain()["tick"].tolist() == [99]


def test_capacity_must_be_a_power_of_two():
    with pytest.raises(Exception, match="power of two"):
        Ring.create(100)


def test_peek_does_not_consume():
    ring = Ring.create(8)
    for i in range(5):
        ring.push(rec(i))
    assert ring.peek_latest(3)["tick"].tolist() == [2, 3, 4]
    assert ring.read_count == 0
    assert len(ring.drain()) == 5


def test_observer_drops_records_whose_slot_may_be_rewritten():
    """An observer never returns a record whose slot the producer has
    rewritten, or may be rewriting, while it copied (a torn record)."""
    ring = Ring.create(4)
    for i in range(4):
        ring.push(rec(i))
    ring.drain()
    ring.push(rec(4))  # record 4 went into record 0's slot; record 5 would go into 1's
    out, seen, lost = ring.peek_since(0)
    assert out["tick"].tolist() == [2, 3, 4] and seen == 5
    assert lost == 2  # record 0 overwritten, record 1 not trusted
    assert ring.peek_latest(4)["tick"].tolist() == [2, 3, 4]
    assert ring.peek_latest(3)["tick"].tolist() == [2, 3, 4]
    out, seen, lost = ring.peek_since(3)
    assert out["tick"].tolist() == [3, 4] and lost == 0


def test_reader_in_another_process():
    name = f"/furuta-rt-test-{os.getpid()}"
    ring = Ring.create(1024, name)
    try:
        for i in range(300):
            ring.push(rec(i))
        code = textwrap.dedent(f"""
            import json, sys
            from furuta_rt.core import Ring
            r = Ring.open({name!r})
            out = r.drain()
            print(json.dumps([int(x) for x in out["tick"]]))
        """)
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
        )
        assert proc.returncode == 0, proc.stderr
        assert __import__("json").loads(proc.stdout) == list(range(300))
        # the other process consumed them: the read counter is shared
        assert ring.read_count == 300
        for i in range(300, 310):
            ring.push(rec(i))
        assert ring.drain()["tick"].tolist() == list(range(300, 310))
    finally:
        ring.unlink()


def test_open_missing_ring_says_what_to_check():
    with pytest.raises(FileNotFoundError, match="is the loop running"):
        Ring.open("/furuta-rt-no-such-ring")
