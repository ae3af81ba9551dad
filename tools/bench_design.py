#!/usr/bin/env python3
"""Benchmark of the design kinds (issue 23), each figure beside a reference
measured in the same run:

* ns per ``lqr`` step (fr_bench_ctrl: the C step in a tight loop) beside
  tau_fl's and tau_pid's (target: lqr <= 50 ns);
* the ``mpc`` solve of configs/design/mpc-fast.yaml (N = 20), the whole
  budget every step (the worst a tick can take), and from the record of
  every tick (solve_ns, solve_iters, fall-backs) of the paper's two
  trajectories, exact and at 1000 counts/rev, free-run; and on the
  real-time thread (1 ms, SCHED_FIFO where allowed) over the simulated rig
  for --rt-s seconds, beside the tick's whole compute time (target: p99
  solve <= 150 us, never over its budget);

    .venv/bin/python tools/bench_design.py [--repeat 5] [--rt-s 10]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

import numpy as np  # noqa: E402

from furuta_rt import config, params  # noqa: E402
from furuta_rt.core import Ring, ctrl_in_struct, ffi, lib  # noqa: E402
from furuta_rt.engine import experiment  # noqa: E402

PAPER = ROOT / "configs" / "paper"
DESIGN = ROOT / "configs" / "design"
IN = dict(q=[0.3, 0.05], dq=[0.4, -0.2], qd1=0.5, dqd1=0.8, ddqd1=-0.3)


def step_ns(cfg: config.Config, n: int) -> float:
    lp = params.loop_params(cfg)
    sink = ffi.new("double *")
    cin = ctrl_in_struct(IN["q"], IN["dq"], IN["qd1"], IN["dqd1"], IN["ddqd1"])
    return lib.fr_bench_ctrl(ffi.addressof(lp, "model"), ffi.addressof(lp, "ctrl"), cin, n, sink)


def pct(a: np.ndarray, p: float) -> float:
    return float(np.percentile(a, p)) if a.size else float("nan")


def mpc_runs(sets=()) -> list:
    rows = []
    for traj in ("slow", "fast"):
        for counts in (0, 1000):
            base = config.load_config(
                DESIGN / "mpc-fast.yaml",
                [
                    *sets,
                    f"plant.counts_per_rev={counts}",
                    *(
                        []
                        if traj == "fast"
                        else ["reference.omega_rad_s=1", "experiment.window_s=[8.71, 15]"]
                    ),
                ],
            )
            r = experiment.free_run(base)
            rec = r.records
            on = rec["state"] == lib.FR_STATE_ENGAGED
            s = rec["solve_ns"][on] / 1e3
            rows.append(
                {
                    "traj": traj,
                    "counts": counts or "exact",
                    "p50": pct(s, 50),
                    "p99": pct(s, 99),
                    "max": float(s.max()),
                    "it99": pct(rec["solve_iters"][on], 99),
                    "itmax": int(rec["solve_iters"][on].max()),
                    "fallbacks": int(rec["solve_fallbacks"][-1]),
                    "ticks": int(on.sum()),
                    "state": r.state,
                }
            )
    return rows


def rt_run(cfg: config.Config, seconds: float) -> dict:
    cfg = config.replace(cfg, {"safety.heartbeat_timeout_s": 0.0})
    loop = experiment.build_loop(cfg)

    ring = Ring.create(1 << 15)
    loop.attach_ring(ring)
    info = loop.start_rt(80, require_realtime=False, hold_dma_latency=False)
    loop.arm()
    got = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        time.sleep(0.05)
        got.append(ring.drain())
    loop.stop_rt()
    got.append(ring.drain())
    rec = np.concatenate([g for g in got if len(g)])
    on = rec["state"] == lib.FR_STATE_ENGAGED
    return {"rec": rec[on], "policy": info.get("policy"), "degraded": info.get("degraded")}


def worst_case(repeat: int) -> dict:
    """Cold solves of mpc-fast from random states with a tight tolerance: the
    time per iteration as the C solve measures it (solve_ns / iters, no cffi
    call in it) and so the cost of the whole budget, the worst a tick takes."""
    cfg = config.load_config(DESIGN / "mpc-fast.yaml", ["controller.mpc.tol_nm=1e-12"])
    lp = params.loop_params(cfg)
    st = ffi.new("fr_ctrl_state *")
    y = ffi.new("double *")
    rng = np.random.default_rng(1)
    per, iters, us = [], [], []
    for _ in range(200 * repeat):
        lib.fr_ctrl_reset(ffi.addressof(lp.ctrl), st, 1e-3)
        x = np.concatenate([rng.uniform(-0.3, 0.3, 2), rng.uniform(-2, 2, 2)])
        inp = ctrl_in_struct(list(x[:2]), list(x[2:]), 0.5, 1.0, -2.0)
        lib.fr_ctrl_step(ffi.addressof(lp.model), ffi.addressof(lp.ctrl), st, inp, y)
        per.append(st.solve.ns / st.solve.iters)
        iters.append(st.solve.iters)
        us.append(st.solve.ns / 1e3)
    budget = cfg.controller.mpc.max_iter
    k = int(np.argmax(iters))
    return {
        "n": len(per),
        "ns_per_iter": float(np.median(per)),
        "budget": budget,
        "budget_us": float(np.median(per)) * budget / 1e3,
        "max_iters": int(iters[k]),
        "max_us": float(us[k]),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rt-s", type=float, default=10.0)
    a = ap.parse_args()
    n = 2_000_000
    print("controller step, ns (C, tight loop; median of", a.repeat, "runs)")
    for name, path in (
        ("lqr", DESIGN / "lqr-fast.yaml"),
        ("fl", PAPER / "fl-fast.yaml"),
        ("pid", PAPER / "pid-fast.yaml"),
    ):
        cfg = config.load_config(path)
        t = statistics.median(step_ns(cfg, n) for _ in range(a.repeat))
        print(f"  {name:4s} {t:7.1f} ns" + ("   (target <= 50 ns)" if name == "lqr" else ""))
    w = worst_case(a.repeat)
    print(
        f"  mpc-fast cold solves (tol 1e-12, {w['n']} random states): {w['ns_per_iter']:.0f} ns per "
        f"iteration (median), so the whole budget of {w['budget']} iterations is "
        f"{w['budget_us']:.1f} us; the longest solve took {w['max_iters']} iterations, {w['max_us']:.1f} us"
    )
    m = config.load_config(DESIGN / "mpc-fast.yaml").controller.mpc
    print(
        f"\nmpc-fast (N = {m.horizon} moves of {m.block} periods, |tau| <= "
        f"{m.tau_max_nm:g} N*m, budget {m.max_iter}), free-run, every engaged tick's record (us):"
    )
    print("  traj  counts   p50     p99     max    iters p99/max  fall-backs  ticks  end")
    for r in mpc_runs():
        print(
            f"  {r['traj']:4s}  {r['counts']!s:6s} {r['p50']:6.2f}  {r['p99']:6.2f}  {r['max']:7.2f}"
            f"   {r['it99']:5.0f}/{r['itmax']:<5d}   {r['fallbacks']:5d}   {r['ticks']:6d}  {r['state']}"
        )
    if a.rt_s > 0:
        cfg = config.load_config(DESIGN / "mpc-fast.yaml", ["plant.counts_per_rev=1000"])
        out = rt_run(cfg, a.rt_s)
        rec = out["rec"]
        s, c = rec["solve_ns"] / 1e3, rec["compute_ns"] / 1e3
        print(
            f"\nreal-time thread, {a.rt_s:g} s at 1 ms ({out['policy']}"
            f"{', degraded' if out['degraded'] else ''}), mpc-fast at 1000 counts/rev:"
        )
        print(
            f"  mpc solve  p50 {pct(s, 50):6.2f}  p99 {pct(s, 99):6.2f}  max {s.max():7.2f} us"
            f"   (target p99 <= 150 us)"
        )
        print(
            f"  whole tick p50 {pct(c, 50):6.2f}  p99 {pct(c, 99):6.2f}  max {c.max():7.2f} us"
            f"   (read, estimate, solve, limits, write, record)"
        )
        print(
            f"  fall-backs {int(rec['solve_fallbacks'][-1]) if len(rec) else 0} of {len(rec)} ticks"
        )


if __name__ == "__main__":
    main()
