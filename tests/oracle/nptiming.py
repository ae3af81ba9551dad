"""The timing histogram's buckets, independently: by floating-point log2
and the bucket's definition (4 per octave from 1024 ns), not the C's bit
arithmetic."""

from __future__ import annotations

import math

import numpy as np

N = 105


def bucket(ns: int) -> int:
    if ns < 1024:
        return 0
    o = int(math.floor(math.log2(ns)))
    # the quarter of the octave [2^o, 2^(o+1)) that ns falls in
    s = int(math.floor((ns / 2.0**o - 1.0) * 4.0))
    return min(1 + (o - 10) * 4 + s, N - 1)


def histogram(values_ns) -> np.ndarray:
    h = np.zeros(N, dtype=np.int64)
    for v in values_ns:
        h[bucket(int(v))] += 1
    return h


def worst(ticks, values_ns, n: int = 8) -> list:
    """The n largest (value, tick) pairs, largest first (ties: the earlier tick)."""
    pairs = sorted(zip(values_ns, ticks), key=lambda p: (-p[0], p[1]))[:n]
    return [(int(t), int(v)) for v, t in pairs]
