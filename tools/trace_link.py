#!/usr/bin/env python3
"""Who the pseudo-terminal's kernel worker waited for: one link run under
ftrace, the command's crossing taken apart (docs/link-protocol.md, "Timing").

Each tick's write() to the pty queues `flush_to_ldisc` on an unbound kernel
worker (kworker/u*, SCHED_OTHER); the device wakes only when that worker
runs.  This runs `furuta-rt run` on configs/rig/link-emulated.yaml (as
tools/bench_link.py does) with the scheduler's and the workqueue's trace
events on, and prints, for the loop thread's writes: the worker's wait
(write -> the work starting) p50/p99, the waits over --late-us, and for
those, whose task held the worker's CPU longest, marked `ours` when it is a
thread of this process or the emulated device.

Needs root and tracefs (mounted at /sys/kernel/tracing if it is not).

    sudo .venv/bin/python tools/trace_link.py --seconds 10
    sudo .venv/bin/python tools/trace_link.py --seconds 10 --set loop.cpu=-1 \\
        --set backend.link.rx_cpu=-1 --set backend.link.emulated.cpu=-1
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_link

T = Path("/sys/kernel/tracing")
EVENTS = ["sched:sched_switch", "sched:sched_wakeup", "sched:sched_migrate_task",
          "workqueue:workqueue_queue_work", "workqueue:workqueue_execute_start"]  # fmt: skip
LINE = re.compile(r"^\s*(.+)-(\d+)\s+\(\s*(\S+)\)\s+\[(\d+)\]\s+\S+\s+([\d.]+): (\w+): (.*)$")
Task = Tuple[str, int]  # comm, pid


def put(name: str, value: str) -> None:
    (T / name).write_text(value)


def trace_run(seconds: float, sets: List[str], buffer_kb: int) -> Tuple[str, Dict[str, Any]]:
    if not (T / "trace").exists():
        subprocess.run(["mount", "-t", "tracefs", "nodev", str(T)], check=True)
    old_kb = (T / "buffer_size_kb").read_text().split()[0]
    put("tracing_on", "0")
    put("trace", "")
    put("buffer_size_kb", str(buffer_kb))
    put("options/record-tgid", "1")
    put("set_event", "\n".join(EVENTS) + "\n")
    try:
        put("tracing_on", "1")
        fig = bench_link.run_link(seconds, 80, sets)
        put("tracing_on", "0")
        text = (T / "trace").read_text()
    finally:
        put("tracing_on", "0")
        put("set_event", "")
        put("trace", "")
        put("options/record-tgid", "0")
        put("buffer_size_kb", old_kb)
    return text, fig


def analyse(text: str, me: int, late_us: float) -> Dict[str, Any]:
    """The worker's waits after the loop thread's writes (the loop: the
    SCHED_FIFO thread of this process at loop.priority 80, prio 19)."""
    lines = text.splitlines()
    tgid: Dict[int, int] = {}
    loop_tids = {int(m.group(1)) for m in (re.search(r"prev_pid=(\d+) prev_prio=19 ", x)
                                           for x in lines) if m}  # fmt: skip
    cur: Dict[int, Task] = {}
    pend: Dict[str, Dict[str, Any]] = {}
    waits: List[Tuple[float, collections.Counter[Task]]] = []

    def held(p: Dict[str, Any], t: float) -> None:
        if p["cpu"] is not None and t > p["lt"]:
            p["by"][cur.get(p["cpu"], ("?", 0))] += t - p["lt"]
        p["lt"] = t

    for x in lines:
        m = LINE.match(x)
        if not m:
            continue
        pid, cpu, t, ev, f = (
            int(m.group(2)),
            int(m.group(4)),
            float(m.group(5)),
            m.group(6),
            m.group(7),
        )
        if m.group(3).isdigit():
            tgid[pid] = int(m.group(3))
        if (
            ev == "workqueue_queue_work"
            and "flush_to_ldisc" in f
            and pid in loop_tids
            and tgid.get(pid) == me
        ):
            work = re.search(r"struct=(\S+)", f)
            if work:
                pend[work.group(1)] = {"q": t, "lt": t, "cpu": None, "by": collections.Counter()}
        elif ev == "sched_wakeup" and "comm=kworker" in f:
            tc = re.search(r"target_cpu=(\d+)", f)
            for p in pend.values():
                if p["cpu"] is None and tc:
                    p["cpu"], p["lt"] = int(tc.group(1)), t
        elif ev == "sched_migrate_task" and "comm=kworker" in f:
            dc = re.search(r"dest_cpu=(\d+)", f)
            for p in pend.values():
                if p["cpu"] is not None and dc:
                    held(p, t)
                    p["cpu"] = int(dc.group(1))
        elif ev == "workqueue_execute_start" and "flush_to_ldisc" in f:
            work = re.search(r"struct (\S+):", f)
            p = pend.pop(work.group(1), None) if work else None
            if p:
                held(p, t)
                waits.append(((t - p["q"]) * 1e6, p["by"]))
        if ev == "sched_switch":
            for p in pend.values():
                if p["cpu"] == cpu:
                    held(p, t)
            nx = re.search(r"next_comm=(.*) next_pid=(\d+) next_prio", f)
            if nx:
                cur[cpu] = (nx.group(1), int(nx.group(2)))
    ws = sorted(w for w, _ in waits)
    first: collections.Counter[str] = collections.Counter()
    ours = 0
    for w, by in waits:
        if w <= late_us or not by:
            continue
        (comm, pid), _ = by.most_common(1)[0]
        mine = tgid.get(pid) == me or comm == "furuta-dev"
        ours += mine
        first[f"{comm}[{pid}]{' ours' if mine else ''}"] += 1
    n = len(ws)
    return {
        "writes": n,
        "worker_wait_us": {
            "p50": round(ws[n // 2], 1) if n else None,
            "p99": round(ws[int((n - 1) * 0.99)], 1) if n else None,
        },  # fmt: skip
        f"waits_over_{late_us:g}_us": sum(w > late_us for w in ws),
        "ours_first": ours,
        "first_in_line": dict(first.most_common(8)),
    }


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--late-us", type=float, default=150.0)
    ap.add_argument("--buffer-kb", type=int, default=100000, help="trace buffer per CPU")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    if os.geteuid() != 0:
        print("trace_link: needs root (ftrace)", file=sys.stderr)
        return 2
    text, fig = trace_run(a.seconds, a.set, a.buffer_kb)
    out = {
        "placement_cpus": fig["placement_cpus"],
        "link": {k: fig[k] for k in ("round_trip_us", "missed", "crossings")},
        "worker": analyse(text, os.getpid(), a.late_us),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
