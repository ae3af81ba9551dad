"""The real-time thread from Python: start it as configured (warning once
when it runs degraded), the live one-line status, and the loop's timing
statistics of a run.  The supervision itself (arming, drain, heartbeat, stop)
is :mod:`furuta_rt.runtime.supervisor`'s.
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable, Dict, Optional, Set, TextIO

import numpy as np

from furuta_rt.config.types import Config
from furuta_rt.core import RT_LIMITS_HINT, Loop, Ring, lib
from furuta_rt.runtime import timing

FR_STATE_IDLE = int(lib.FR_STATE_IDLE)


class StatusLine:
    """A one-line live status, rewritten in place a few times a second."""

    def __init__(
        self, stream: TextIO, interval_s: float = 0.25, waiting_for: Optional[str] = None
    ) -> None:
        self.stream: Optional[TextIO] = stream
        self.interval_s = interval_s
        self._next = 0.0
        #: what an armed loop that has not engaged waits for (see catch_text)
        self.waiting_for = waiting_for

    def update(
        self, rec: np.void, overruns: int, worst_latency_us: float, force: bool = False
    ) -> None:
        now = time.monotonic()
        if not force and now < self._next:
            return
        self._next = now + self.interval_s
        if self.waiting_for and int(rec["flags"]) & lib.FR_RECF_CATCHING:  # the tick waits
            self._write(
                f"\r waiting for {self.waiting_for}: now q2 {rec['q2_m']:+.3f} rad, "
                f"dq2 {rec['dq2_est']:+.2f} rad/s "
            )
            return
        self._write(
            f"\r t {rec['t']:7.3f} s  q1 {rec['q1_m']:+.3f}  q2 {rec['q2_m']:+.3f} rad  "
            f"tau {rec['tau']:+.3f} N·m  overruns {overruns}  worst latency {worst_latency_us:.0f} us "
        )

    def close(self) -> None:
        self._write("\n")

    def _write(self, text: str) -> None:
        """A terminal that went away (SIGHUP, a dropped ssh session) ends the
        status line, never the run."""
        if self.stream is None:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):
            self.stream = None


class LineProgress(StatusLine):
    """Progress of a long real-time run as whole lines (a log, a pipe, a
    terminal alike): ``what: t 5.0 of 20 s`` every ``every_s`` of run time."""

    def __init__(self, stream: TextIO, what: str, total_s: float, every_s: float = 5.0) -> None:
        super().__init__(stream)
        self.what, self.total_s, self.every_s = what, total_s, every_s
        self._next_t = every_s

    def update(
        self, rec: np.void, overruns: int, worst_latency_us: float, force: bool = False
    ) -> None:
        t = float(rec["t"])
        if int(rec["state"]) == FR_STATE_IDLE or (t < self._next_t and not force):
            return
        self._next_t = (t // self.every_s + 1) * self.every_s
        self._write(
            f"  {self.what}: t {t:.1f} of {self.total_s:g} s, q1 {rec['q1_m']:+.3f} rad, "
            f"overruns {overruns}\n"
        )

    def close(self) -> None:
        pass


def catch_text(cfg: Config) -> Optional[str]:
    """What an armed run waits for before control engages (arming.mode:
    catch): the catch window; None for a swing-up (it engages at once)."""
    a = cfg.arming
    if a.mode != "catch":
        return None
    return (
        f"the catch: |q2| <= {a.catch_q2_rad:g} rad and both speeds <= "
        f"{a.catch_speed_rad_s:g} rad/s for {a.catch_hold_s:g} s (lift the pendulum upright)"
    )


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
        "timing": timing.from_stats(st),  # the loop's own log-spaced histograms
    }


def keep_off_cpu(cpu: int) -> Callable[[], None]:
    """Give a pinned loop its CPU: move this process's threads that are not
    real-time (the supervisor, the log writer; threads they start inherit it)
    off `cpu`, and return what puts them back.

    Why (docs/link-protocol.md, "Timing"): a tick's write to a tty wakes the
    kernel's tty worker, a normal-priority kworker, often on the tick's CPU.
    A normal thread of ours that the tick preempted there resumes first (it
    keeps the rest of its slice; under autogroups even at SCHED_IDLE) and
    the worker waits for it: 0.4 ms now and then, measured.  Nothing to
    move with cpu -1, one CPU, or where the scheduler refuses (best effort,
    as the pinning)."""
    saved: Dict[int, Set[int]] = {}
    if cpu >= 0 and hasattr(os, "sched_setaffinity"):
        for name in os.listdir("/proc/self/task"):
            tid = int(name)
            try:
                if os.sched_getscheduler(tid) in (os.SCHED_FIFO, os.SCHED_RR):
                    continue  # an RT thread has its own placement
                mask = os.sched_getaffinity(tid)
                rest = mask - {cpu}
                if rest and rest != mask:
                    os.sched_setaffinity(tid, rest)
                    saved[tid] = mask
            except OSError:  # ended meanwhile, or not ours to move
                continue

    def restore() -> None:
        for tid, mask in saved.items():
            try:
                os.sched_setaffinity(tid, mask)
            except OSError:
                pass
        saved.clear()

    return restore


def start(loop: Loop, cfg: Config, warn: Callable[[str], None]) -> Dict[str, Any]:
    """Start the RT thread as configured; warn once if it runs degraded."""
    lc = cfg.loop
    info = loop.start_rt(
        priority=lc.priority,
        cpu=lc.cpu,
        stack_kib=lc.stack_kib,
        require_realtime=lc.require_realtime,
        hold_dma_latency=lc.hold_dma_latency,
    )
    if info["degraded"]:
        warn(
            "running without real-time guarantees (loop.require_realtime: false): "
            + info["message"]
            + " "
            + RT_LIMITS_HINT
        )
    if lc.hold_dma_latency and not info["dma_latency_held"]:
        warn(
            "loop.hold_dma_latency: /dev/cpu_dma_latency could not be opened for writing, so "
            "the CPUs may enter deep idle states (wake-up latency of tens of µs); run as root "
            "or give the service group write access (docs/operator.md: the udev rule for cpu_dma_latency), "
            "or set loop.hold_dma_latency: false to silence this"
        )
    return info
