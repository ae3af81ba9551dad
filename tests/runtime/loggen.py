"""A run log of any length, made fast (tests and tools/bench_export.py):
records with a tick, two engagements, a sine on q1 and tau, written in
blocks of 1000 as the drain writes them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from furuta_rt import config
from furuta_rt.core import RECORD_DTYPE, lib
from furuta_rt.engine import logs


def make_log(path: Path, n: int, block: int = 1000, q1_nan_below: int = 0) -> Path:
    """``q1_nan_below``: the records before that tick have no true q1 (NaN,
    as on hardware): all of them for a hardware run."""
    cfg = config.defaults()
    w = logs.LogWriter(path, logs.header(cfg))
    half = n // 2
    for a in range(0, n, block):
        r = np.zeros(min(block, n - a), dtype=RECORD_DTYPE)
        k = np.arange(a, a + len(r))
        r["tick"] = k
        r["t"] = np.where(k < half, k, k - half) * 1e-3
        r["q1"] = np.where(k < q1_nan_below, np.nan, np.sin(k * 1e-3))
        r["q1_m"] = np.round(np.sin(k * 1e-3) * 651.9) / 651.9
        r["qd1"] = 0.5 * np.sin(k * 2e-3)
        r["tau"] = np.cos(k * 1e-3)
        r["state"] = lib.FR_STATE_ENGAGED
        r["flags"][(k == 0) | (k == half)] = lib.FR_RECF_ENGAGED
        w.records(r)
        if a == 0:
            w.event("engage", t=0.0)
    w.event("stop")
    w.close()
    return path
