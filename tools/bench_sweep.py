#!/usr/bin/env python3
"""Benchmark of sweep execution, every figure measured in the same run:

  * single experiments, each a `furuta-rt run --free-run` process (what a
    shell loop does), and the single free-run inside one process
    (fr_loop_run with per-tick records, the reference the batch replaces);
  * the batch path (csrc/batch.c) in this process: one lane and the default
    lanes side by side, ms of one core per experiment;
  * the local process pool with 1 and 2 workers, and Dask (a LocalCluster
    with the same number of worker processes), on the same N experiments:
    experiments per second and per core, Dask's cost over the pool;
  * the RK4 substeps trade-off: 2 substeps against the configured 10, speed
    and the change in MAV{e}.

    .venv/bin/python tools/bench_sweep.py [--n 1000] [--workers 2] [--config configs/paper/fl-fast.yaml]

Targets (issue 16, on a 2-core machine): a 15 s fl-fast experiment (RK4,
10 substeps) <= 15 ms of one core through the batch path; 2 workers >= 1.8x
one; Dask <= 10 % over the local pool on 1000 experiments.  On a shared VM
only the ratios to figures of the same run mean much.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from furuta_rt import config, core, params
from furuta_rt.core import ffi
from furuta_rt.engine import experiment
from furuta_rt.study import sweep as sw
from furuta_rt.study import sweep_exec

ROOT = Path(__file__).resolve().parent.parent


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def workers_cpu(pids: list) -> float:
    """CPU time (s) of the Dask worker processes so far (psutil comes with
    distributed)."""
    import psutil

    total = 0.0
    for pid in pids:
        t = psutil.Process(pid).cpu_times()
        total += t.user + t.system
    return total


def own_cpu() -> float:
    return time.process_time()


def batch_cpu(exps: object, m: int, lanes: int, reps: int = 3) -> tuple:
    """(best wall, best CPU time of this thread) of one batch call, s."""
    walls, cpus = [], []
    for _ in range(reps):
        c0 = time.thread_time()
        walls.append(core.batch_run(exps, m, lanes)[1])
        cpus.append(time.thread_time() - c0)
    return min(walls), min(cpus)


def same(a: dict, b: dict) -> bool:
    return {k: repr(v) for k, v in a.items()} == {k: repr(v) for k, v in b.items()}


def items_for(cfg: config.Config, n: int) -> list:
    """n points: a grid over kp (1 .. 3), so every experiment differs."""
    spec = sw.parse_spec({"axes": {"controller.fl.kp": {"linspace": [1.0, 3.0, n]}}})
    pts = sw.points(spec, cfg)
    return [(p.index, p.cfg) for p in pts if p.cfg is not None]


def overrides_for(cfg: config.Config, n: int) -> tuple:
    """The same points as `furuta-rt sweep` ships them: (index, overrides)
    items over one base config."""
    spec = sw.parse_spec({"axes": {"controller.fl.kp": {"linspace": [1.0, 3.0, n]}}})
    pts = sw.points(spec, cfg)
    return [(p.index, p.overrides) for p in pts if p.overrides is not None], sw.sweep_base(
        spec, cfg
    )


def line(
    name: str, n: int, wall: float, cores: float, cpu: float = float("nan"), note: str = ""
) -> None:
    rate = n / wall
    print(
        f"{name:44} {n:6d} {wall:8.2f} s {rate:9.1f}/s {rate / cores:9.1f}/s/core "
        f"{cpu / n * 1e3:9.2f} ms  {note}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper" / "fl-fast.yaml"))
    ap.add_argument("--n", type=int, default=1000, help="experiments for the pool and Dask")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--processes",
        type=int,
        default=10,
        help="`run --free-run` processes for the shell-loop figure",
    )
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument(
        "--rounds",
        type=int,
        default=2,
        help="rounds of one worker / pool / Dask, alternated; the best of each",
    )
    a = ap.parse_args()
    cfg = config.load_config(a.config)
    n = a.n
    print(
        f"{a.config}: {cfg.experiment.duration_s:g} s experiments, RK4 "
        f"{cfg.plant.substeps} substeps, {cfg.plant.counts_per_rev} counts/rev; "
        f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}"
    )
    print(f"{'':44} {'exps':>6} {'wall':>10} {'rate':>11} {'per core':>16} {'CPU/exp':>12}")

    # 1. a shell loop over `run --free-run` processes
    c0, t0 = children_cpu(), time.perf_counter()
    for _ in range(a.processes):
        subprocess.run(
            [sys.executable, "-m", "furuta_rt", "run", "--config", a.config, "--free-run"],
            check=True,
            stdout=subprocess.DEVNULL,
            cwd=ROOT,
        )
    line(
        "`run --free-run` processes, one at a time",
        a.processes,
        time.perf_counter() - t0,
        1,
        children_cpu() - c0,
    )

    # 2. the single free-run in this process (per-tick records), the reference
    reps = 20
    c0, t0 = own_cpu(), time.perf_counter()
    walls = [experiment.free_run(cfg).sim_wall_s for _ in range(reps)]
    line(
        "free_run in-process (fr_loop_run, records)",
        reps,
        time.perf_counter() - t0,
        1,
        own_cpu() - c0,
        f"C loop alone: min {min(walls) * 1e3:.1f} ms",
    )

    # 3. the batch path in this process, by lanes
    m = min(n, 64)
    exps = ffi.new("fr_batch_exp[]", m)
    for i, (_, c) in enumerate(items_for(cfg, m)):
        params.batch_exp(exps[i], c)
    for lanes in (1, 2, 4, 8):
        best_wall, best_cpu = batch_cpu(exps, m, lanes)
        line(
            f"batch path, {lanes} lane{'s' if lanes > 1 else ' '} (C call, best of 3)",
            m,
            best_wall,
            1,
            best_cpu,
            "target <= 15 ms of one core" if lanes == 4 else "",
        )

    # 4. the local pool and Dask on the same n experiments
    t0 = time.perf_counter()
    items, base = overrides_for(cfg, n)
    prep = time.perf_counter() - t0
    print(
        f"  (making and checking the {n} points' configs in the parent: {prep:.2f} s, "
        "not in the figures below)"
    )
    client = cluster = None
    dask_pids: list = []
    if not a.no_dask:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            print("Dask: not installed (pip install 'furuta-rt[cluster]')")
        else:
            cluster = LocalCluster(
                n_workers=a.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=40,
            )
            client = Client(cluster)
            sweep_exec.execute(items[: 4 * a.workers], client=client, base=base)  # warm up
            dask_pids = list(client.run(os.getpid).values())
    # the best wall and the least CPU of each engine over the rounds (on a busy
    # machine both only grow with the other load)
    best = {"one": (1e9, 1e9), "pool": (1e9, 1e9), "dask": (1e9, 1e9)}
    ref = None
    for rnd in range(a.rounds):  # alternated, best of each: a busy machine's noise
        for what in ("one", "pool", "dask"):
            if what == "dask" and client is None:
                continue
            c0, o0, t0 = children_cpu(), own_cpu(), time.perf_counter()
            d0 = workers_cpu(dask_pids) if what == "dask" else 0.0
            if what == "one":
                rows, _ = sweep_exec.execute(items, workers=1, base=base)
            elif what == "pool":
                rows, _ = sweep_exec.execute(items, workers=a.workers, base=base)
            else:
                rows, _ = sweep_exec.execute(items, client=client, base=base)
            w = time.perf_counter() - t0
            # all the CPU the engine took: this process (for Dask: the scheduler, the
            # nannies and the client) and its workers
            cpu = own_cpu() - o0 + (children_cpu() - c0 if what == "pool" else 0.0)
            if what == "dask":
                cpu += workers_cpu(dask_pids) - d0
            best[what] = (min(best[what][0], w), min(best[what][1], cpu))
            ref = ref or rows
            assert same(rows, ref)
        print(f"  round {rnd + 1}: load average {os.getloadavg()[0]:.2f}")
    w1, cpu1 = best["one"]
    w2, cpu2 = best["pool"]
    line("in this process (--workers 1)", n, w1, 1, cpu1)
    line(
        f"local pool, {a.workers} workers",
        n,
        w2,
        a.workers,
        cpu2,
        f"{w1 / w2:.2f}x one worker (target >= 1.8x)",
    )
    if client is not None:
        w3, cpu3 = best["dask"]
        line(
            f"Dask LocalCluster, {a.workers} worker processes",
            n,
            w3,
            a.workers,
            cpu3,
            note=f"wall {100 * (w3 / w2 - 1):+.1f} %, CPU {100 * (cpu3 / cpu2 - 1):+.1f} % "
            "against the pool (target <= +10 %)",
        )
        client.close()
        cluster.close()

    # 5. RK4 substeps: 2 against 10
    c2 = config.load_config(a.config, ["plant.substeps=2"])
    e10, e2 = experiment.free_run(cfg).indexes, experiment.free_run(c2).indexes
    ex = ffi.new("fr_batch_exp[]", m)
    for i, (_, c) in enumerate(items_for(c2, m)):
        params.batch_exp(ex[i], c)
    b2 = batch_cpu(ex, m, 4)[1]
    b10 = batch_cpu(exps, m, 4)[1]
    print(
        f"RK4 2 substeps against {cfg.plant.substeps}: batch {b2 / m * 1e3:.2f} against "
        f"{b10 / m * 1e3:.2f} ms of one core per experiment ({b10 / b2:.1f}x); MAV{{e}} "
        f"{e2['mav_e']:.12g} against {e10['mav_e']:.12g} (difference "
        f"{abs(e2['mav_e'] - e10['mav_e']):.1e} rad), RMS{{tau}} difference "
        f"{abs(e2['rms_tau'] - e10['rms_tau']):.1e} N·m"
    )
    x10 = experiment.free_run(config.load_config(a.config, ["plant.counts_per_rev=0"])).indexes
    x2 = experiment.free_run(
        config.load_config(a.config, ["plant.counts_per_rev=0", "plant.substeps=2"])
    ).indexes
    print(
        f"  the same with exact encoders (counts_per_rev 0): MAV{{e}} difference "
        f"{abs(x2['mav_e'] - x10['mav_e']):.1e} rad, RMS{{tau}} "
        f"{abs(x2['rms_tau'] - x10['rms_tau']):.1e} N·m (quantised encoders turn the RK4 "
        "error into a different count now and then)"
    )


if __name__ == "__main__":
    main()
