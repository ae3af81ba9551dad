#!/usr/bin/env python3
"""Wake-up latency of the furuta-rt loop next to cyclictest's, measured in the
same run on the same machine, alternately.

The furuta-rt loop runs the path `furuta-rt run` takes (the supervisor, its
drain thread, heartbeat and run log; furuta_rt.runtime.run.realtime) on the
sim backend (RK4, 10 substeps), SCHED_FIFO at the given priority and period;
cyclictest (Debian package rt-tests) runs one thread at the same priority
and interval with memory locked.  Both measure latency as actual wake minus
the absolute CLOCK_MONOTONIC deadline; cyclictest in whole microseconds, so
our figures are truncated to whole microseconds too before comparing.

    sudo apt-get install rt-tests      # for cyclictest
    .venv/bin/python tools/bench_rt.py --seconds 20 --rounds 3 [--figure hist.png]

It also prints both histograms (cyclictest's ``-h``, 1 us buckets; the
loop's log-spaced one from its C statistics, the run summary's ``timing``)
and with --figure draws them in one PNG.

Targets (issue 3): p50 and p99 within 1.5x of cyclictest's; tick compute
p99 <= 10 us; zero ring drops at 1 kHz with the Python drain over 60 s
(use --seconds 60).  Needs root or LimitRTPRIO/CAP_SYS_NICE for SCHED_FIFO.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from furuta_rt import config
from furuta_rt.core import lib
from furuta_rt.runtime import run as rtrun

QS = {"p50": 50.0, "p99": 99.0, "p99.9": 99.9, "max": 100.0}


def pct_from_samples(us: np.ndarray) -> Dict[str, float]:
    return {
        k: float(np.max(us)) if q == 100 else float(np.percentile(us, q, method="higher"))
        for k, q in QS.items()
    }


def pct_from_hist(counts: np.ndarray, overflow: int, max_us: float) -> Dict[str, float]:
    total = counts.sum() + overflow
    cum = np.cumsum(counts)
    out = {}
    for k, q in QS.items():
        if q == 100:
            out[k] = float(max_us)
            continue
        need = np.ceil(q / 100.0 * total)
        idx = int(np.searchsorted(cum, need))
        out[k] = float(idx) if idx < len(counts) else float(max_us)
    return out


def run_ours(cfg_path: Path, seconds: float, priority: int, period_us: int, cpu: int) -> Dict:
    cfg = config.load_config(
        cfg_path,
        [
            f"experiment.duration_s={seconds}",
            f"experiment.window_s=[0, {seconds}]",
            f"loop.priority={priority}",
            f"loop.period_s={period_us * 1e-6}",
            f"loop.cpu={cpu}",
            "loop.require_realtime=true",
            "safety.max_consecutive_overruns=0",
        ],
    )
    res = rtrun.realtime(cfg)
    r = res.records
    lat_us = np.floor(r["wake_latency_ns"] / 1000.0)
    comp_us = r["compute_ns"] / 1000.0
    return {
        "lat": pct_from_samples(lat_us),
        "compute": {
            "p50": float(np.percentile(comp_us, 50)),
            "p99": float(np.percentile(comp_us, 99)),
        },
        "samples": len(r),
        "overruns": res.loop["overruns"],
        "drops": res.loop["ring_drops"],
        "policy": res.loop["policy"],
        "engaged": int((r["state"] == lib.FR_STATE_ENGAGED).sum()),
        "trip": res.trip_cause,
        "timing": res.loop["timing"],  # the loop's own log-spaced histograms
    }


def run_cyclictest(exe: str, seconds: float, priority: int, period_us: int, cpu: int) -> Dict:
    with tempfile.TemporaryDirectory() as d:
        hist = Path(d) / "hist.txt"
        cmd = [
            exe,
            "-m",
            "-q",
            "-t",
            "1",
            "-p",
            str(priority),
            "-i",
            str(period_us),
            "-D",
            f"{int(seconds)}",
            "-h",
            "10000",
            f"--histfile={hist}",
        ]
        if cpu >= 0:
            cmd += ["-a", str(cpu)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        counts: List[int] = []
        overflow, max_us = 0, 0.0
        for line in hist.read_text().splitlines():
            if line.startswith("#"):
                if "Histogram Overflows" in line:
                    overflow = int(line.split(":")[1].split()[0])
                elif "Max Latencies" in line:
                    max_us = float(line.split(":")[1].split()[0])
                continue
            parts = line.split()
            if len(parts) >= 2 and parts[0].isdigit():
                counts.append(int(parts[1]))
        c = np.array(counts, dtype=np.int64)
        return {
            "lat": pct_from_hist(c, overflow, max_us),
            "samples": int(c.sum() + overflow),
            "hist": c,  # 1 us buckets from 0 (`cyclictest -h`)
            "overflow": overflow,
        }


def figure(path: str, ours: List[Dict], theirs: List[Dict], title: str) -> None:
    """One PNG: cyclictest's histogram (`-h`, 1 us buckets) beside ours (the
    loop's log-spaced one), each as ticks per us of bucket width, summed over
    the rounds, on log-log axes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6))
    c = np.sum([np.pad(t["hist"], (0, 10000 - len(t["hist"]))) for t in theirs], axis=0)
    nz = np.nonzero(c)[0]
    if len(nz):
        top = int(nz[-1]) + 2
        edges = np.arange(top + 1, dtype=float)
        ax.stairs(c[:top] / c.sum(), np.maximum(edges, 0.1), label="cyclictest -h (1 µs buckets)")
    h = [o["timing"]["wake_latency_us"] for o in ours]
    n = max(len(x["counts"]) for x in h)
    counts = np.sum([np.pad(x["counts"], (0, n - len(x["counts"]))) for x in h], axis=0)
    e = np.array(max(h, key=lambda x: len(x["edges"]))["edges"], dtype=float)
    ax.stairs(
        counts / np.diff(e) / counts.sum(),
        np.maximum(e, 0.1),
        label="furuta-rt loop (log-spaced, C stats)",
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wake-up latency (µs)")
    ax.set_ylabel("fraction of ticks per µs")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="length of each run, s")
    ap.add_argument("--rounds", type=int, default=2, help="alternations (ours, cyclictest)")
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--period-us", type=int, default=1000)
    ap.add_argument("--cpu", type=int, default=-1, help="pin both to this CPU (-1 = no)")
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "paper" / "fl-fast.yaml")
    ap.add_argument(
        "--figure", default=None, help="PNG: cyclictest's histogram beside ours (all rounds)"
    )
    a = ap.parse_args(argv)

    exe = shutil.which("cyclictest")
    if not exe:
        print(
            "cyclictest not found: install it with `sudo apt-get install rt-tests` "
            "(Debian/Ubuntu package rt-tests)",
            file=sys.stderr,
        )
        return 2
    ours, theirs = [], []
    for i in range(a.rounds):
        print(f"round {i + 1}/{a.rounds}: furuta-rt loop {a.seconds:g} s ...", flush=True)
        ours.append(run_ours(a.config, a.seconds, a.priority, a.period_us, a.cpu))
        print(f"round {i + 1}/{a.rounds}: cyclictest {a.seconds:g} s ...", flush=True)
        theirs.append(run_cyclictest(exe, a.seconds, a.priority, a.period_us, a.cpu))

    print()
    print(
        f"wake-up latency, us (SCHED_FIFO prio {a.priority}, period {a.period_us} us, "
        f"{a.seconds:g} s per run; cyclictest's integer-us convention for both)"
    )
    print(f"{'round':>5} {'':10} " + " ".join(f"{k:>8}" for k in QS) + f" {'samples':>9}")
    for i, (o, t) in enumerate(zip(ours, theirs)):
        print(
            f"{i + 1:>5} {'furuta-rt':10} "
            + " ".join(f"{o['lat'][k]:8.0f}" for k in QS)
            + f" {o['samples']:9d}"
        )
        print(
            f"{'':>5} {'cyclictest':10} "
            + " ".join(f"{t['lat'][k]:8.0f}" for k in QS)
            + f" {t['samples']:9d}"
        )
        print(
            f"{'':>5} {'ratio':10} "
            + " ".join(f"{o['lat'][k] / max(t['lat'][k], 1.0):8.2f}" for k in QS)
        )
    print()
    print(
        "furuta-rt tick compute time, us: "
        + ", ".join(
            f"round {i + 1}: p50 {o['compute']['p50']:.2f} p99 {o['compute']['p99']:.2f}"
            for i, o in enumerate(ours)
        )
        + "   (target p99 <= 10)"
    )
    print(
        "furuta-rt ring drops: "
        + ", ".join(str(o["drops"]) for o in ours)
        + "   overruns (periods): "
        + ", ".join(str(o["overruns"]) for o in ours)
        + f"   policy: {ours[0]['policy']}"
    )
    print(
        "furuta-rt ticks with control engaged: "
        + ", ".join(
            f"{o['engaged']}/{o['samples']}"
            + (f" (tripped: {o['trip']})" if o["trip"] != "none" else "")
            for o in ours
        )
        + "   (a trip, e.g. after a long VM stall, leaves the loop ticking at "
        "zero torque)"
    )
    med = {
        k: (
            float(np.median([o["lat"][k] for o in ours])),
            float(np.median([t["lat"][k] for t in theirs])),
        )
        for k in QS
    }
    print(
        "median over rounds, ours / cyclictest: "
        + ", ".join(
            f"{k} {m[0]:.0f}/{m[1]:.0f} = {m[0] / max(m[1], 1.0):.2f}x" for k, m in med.items()
        )
        + "   (target p50, p99 <= 1.5x)"
    )
    print()
    print("wake-up latency histograms, ticks per bucket (all rounds):")
    for i, (o, t) in enumerate(zip(ours, theirs)):
        h = o["timing"]["wake_latency_us"]
        cells = [
            f"[{lo:g},{hi:g}) {c}"
            for lo, hi, c in zip(h["edges"], h["edges"][1:], h["counts"])
            if c
        ]
        print(f"  round {i + 1} furuta-rt (log-spaced): " + ", ".join(cells))
        ct = t["hist"]
        cells = [f"{us} {int(c)}" for us, c in enumerate(ct) if c]
        print(
            f"  round {i + 1} cyclictest (1 us): "
            + ", ".join(cells[:40])
            + (" ..." if len(cells) > 40 else "")
            + (f", overflow {t['overflow']}" if t["overflow"] else "")
        )
    if a.figure:
        figure(
            a.figure,
            ours,
            theirs,
            f"SCHED_FIFO prio {a.priority}, {a.period_us} µs, {a.rounds} x {a.seconds:g} s",
        )
        print(a.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
