"""An experiment on the real-time thread: start the SCHED_FIFO loop, arm it,
drain the log ring, feed the heartbeat, show a live status, stop.

The C thread does every tick; this module only supervises it from Python
(the full supervisor with arming windows and the control socket is
:mod:`furuta_rt.supervisor`).
"""
from __future__ import annotations

import time
from typing import Any, Callable, Dict, List, Optional, TextIO

import numpy as np

from . import params
from .core import Loop, Ring, records
from .experiment import RunResult, build_sim, safe_indexes

Config = Dict[str, Any]
DRAIN_INTERVAL_S = 0.01


class StatusLine:
    """A one-line live status, rewritten in place a few times a second."""

    def __init__(self, stream: TextIO, interval_s: float = 0.25) -> None:
        self.stream = stream
        self.interval_s = interval_s
        self._next = 0.0

    def update(self, rec: np.void, overruns: int, worst_latency_us: float, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now < self._next:
            return
        self._next = now + self.interval_s
        self.stream.write(
            f"\r t {rec['t']:7.3f} s  q1 {rec['q1_m']:+.3f}  q2 {rec['q2_m']:+.3f} rad  "
            f"tau {rec['tau']:+.3f} N·m  overruns {overruns}  worst latency {worst_latency_us:.0f} us "
        )
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def percentiles_us(values_ns: np.ndarray, qs: Dict[str, float]) -> Dict[str, float]:
    if len(values_ns) == 0:
        return {k: 0.0 for k in qs}
    v = values_ns.astype(float) / 1e3
    return {k: (float(v.max()) if q == 100 else float(np.percentile(v, q))) for k, q in qs.items()}


def loop_summary(loop: Loop, ring: Ring, recs: np.ndarray) -> Dict[str, Any]:
    st = loop.stats()
    info = loop.rt_info or {}
    lat = recs["wake_latency_ns"]
    comp = recs["compute_ns"]
    return {
        "policy": info.get("policy", "none"),
        "priority": info.get("priority", 0),
        "degraded": info.get("degraded", False),
        "mlocked": info.get("mlocked", False),
        "dma_latency_held": info.get("dma_latency_held", False),
        "ticks": st["ticks"],
        "overruns": st["overruns"],
        "ring_drops": ring.drops,
        "clamped": st["clamped"],
        "wake_latency_us": percentiles_us(lat, {"p50": 50, "p99": 99, "p999": 99.9, "max": 100}),
        "compute_us": percentiles_us(comp, {"p50": 50, "p99": 99, "max": 100}),
    }


def start(loop: Loop, cfg: Config, warn: Callable[[str], None]) -> Dict[str, Any]:
    """Start the RT thread as configured; warn once if it runs degraded."""
    lc = cfg["loop"]
    info = loop.start_rt(priority=lc["priority"], cpu=lc["cpu"], stack_kib=lc["stack_kib"],
                         require_realtime=lc["require_realtime"],
                         hold_dma_latency=lc["hold_dma_latency"])
    if info["degraded"]:
        warn("running without real-time guarantees (loop.require_realtime: false): "
             + info["message"])
    if lc["hold_dma_latency"] and not info["dma_latency_held"]:
        warn("loop.hold_dma_latency: /dev/cpu_dma_latency could not be opened for writing, so "
             "the CPUs may enter deep idle states (wake-up latency of tens of µs); run as root "
             "or give the service group write access (README: udev rule for cpu_dma_latency), "
             "or set loop.hold_dma_latency: false to silence this")
    return info


def run_realtime(cfg: Config, status: Optional[StatusLine] = None,
                 warn: Callable[[str], None] = lambda m: None,
                 ring_name: Optional[str] = None, stop_on_trip: bool = True) -> RunResult:
    """Run the experiment paced by the real-time thread over the sim backend,
    without the supervisor's arming (the loop engages at its first tick).
    ``stop_on_trip=False`` keeps the loop ticking (at zero torque) after a
    trip until duration_s, for benchmarks."""
    loop = build_sim(cfg)
    ring = Ring.create(cfg["loop"]["ring_capacity"], ring_name)
    loop.attach_ring(ring)
    n = params.n_ticks(cfg)
    duration = cfg["experiment"]["duration_s"]
    chunks: List[np.ndarray] = []
    got = 0
    worst = 0
    t_start = time.monotonic()
    try:
        start(loop, cfg, warn)
        loop.arm()
        while True:
            loop.heartbeat()
            time.sleep(DRAIN_INTERVAL_S)
            chunk = ring.drain()
            if len(chunk):
                chunks.append(chunk)
                got += len(chunk)
                worst = max(worst, int(chunk["wake_latency_ns"].max()))
                if status:
                    status.update(chunk[-1], int(chunk[-1]["overruns"]), worst / 1e3)
                last = chunk[-1]
                if (stop_on_trip and last["state"] != 1) or last["t"] >= duration - 1e-9:
                    break
            if not loop.rt_alive:
                break
    finally:
        loop.stop_rt()  # the last tick writes zero torque
        tail = ring.drain()
        if len(tail):
            chunks.append(tail)
        if status:
            status.close()
        ring.unlink()
    wall = time.monotonic() - t_start
    recs = np.concatenate(chunks) if chunks else records(0)
    t1, t2 = cfg["experiment"]["window_s"]
    # the run is the ticks from engagement to duration_s; the ticks after it
    # (until the stop was seen) and the final zero-torque tick stay in the log
    run = recs[(recs["t"] <= duration + 1e-9) & (recs["state"] == 1)]
    return RunResult(recs, safe_indexes(run, t1, t2), sim_wall_s=wall,
                     loop=loop_summary(loop, ring, recs), trip_cause=loop.trip_cause,
                     state=_final_state(recs))


def _final_state(recs: np.ndarray) -> str:
    """TRIPPED if the run tripped, else the state before the stop tick."""
    if len(recs) and (recs["state"] == 2).any():
        return "TRIPPED"
    return "ARMED" if len(recs) else "DISARMED"
