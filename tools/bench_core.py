#!/usr/bin/env python3
"""Benchmark of the C core against a pure-numpy implementation of the same
loop (tests/oracle/npref.py), run in the same process.

Prints, per controller: ns per controller step, ns per plant tick (RK4,
10 substeps), and the wall time and x real time of the 15 s paper
experiment through the C loop; each next to the numpy figure.

    .venv/bin/python tools/bench_core.py [--repeat 5]

Targets (issue 2): controller step <= 200 ns, plant tick <= 2 us, 15 s
experiment <= 30 ms (>= 500x real time).  Issue 12: the Kalman velocity
estimate <= 60 ns per step, printed beside eq. (60)'s.  Issue 14: the swing-up
step <= 150 ns, next to the numpy swing-up law of tests/oracle/npref_swingup.py.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

import numpy as np  # noqa: E402
from oracle import (
    npref,  # noqa: E402
    npref_swingup,  # noqa: E402
)

from furuta_rt import config, params
from furuta_rt.core import ctrl_in_struct, ffi, lib  # noqa: E402
from furuta_rt.engine import experiment
from furuta_rt.hw import plant

CONFIGS = ROOT / "configs" / "paper"
IN = dict(q=[0.3, 0.05], dq=[0.4, -0.2], qd1=0.5, dqd1=0.8, ddqd1=-0.3)


def numpy_ctrl_ns(kind: str, n: int) -> float:
    th, be, g = npref.THETA_PAPER, npref.BETA, npref.PAPER_GAINS[kind]
    q, dq = np.array(IN["q"]), np.array(IN["dq"])
    pid = npref.PidRef(g["k_pd"], g["k_i"], 1e-3) if kind == "pid" else None
    t0 = time.perf_counter_ns()
    for _ in range(n):
        if kind == "fl":
            npref.tau_fl(th, be, q, dq, IN["qd1"], IN["dqd1"], IN["ddqd1"], **g)
        elif kind == "pid":
            pid.step(q, dq, IN["qd1"], IN["dqd1"])
        else:
            npref.tau_ot(th, be, q, dq, IN["qd1"], IN["dqd1"], IN["ddqd1"], **g)
    return (time.perf_counter_ns() - t0) / n


def c_ctrl_ns(cfg: config.Config, n: int) -> float:
    lp = params.loop_params(cfg)
    sink = ffi.new("double *")
    cin = ctrl_in_struct(IN["q"], IN["dq"], IN["qd1"], IN["dqd1"], IN["ddqd1"])
    return lib.fr_bench_ctrl(ffi.addressof(lp, "model"), ffi.addressof(lp, "ctrl"), cin, n, sink)


def c_plant_ns(cfg: config.Config, n: int) -> float:
    pl = ffi.new("fr_plant *")
    lib.fr_plant_init(pl, plant.plant_params(cfg))
    return lib.fr_bench_plant(pl, 0.05, 1e-3, n)


def numpy_plant_ns(n: int) -> float:
    x = np.zeros(4)
    t0 = time.perf_counter_ns()
    for i in range(n):
        x = npref.rk4_step(npref.THETA_PAPER, npref.BETA, x, 0.05 if i & 1 else -0.05, 1e-3, 10)
    return (time.perf_counter_ns() - t0) / n


#: the velocity estimates timed (both joints per step), 1000 counts/rev
VELOCITY_METHODS = [
    ("eq. (60)", {"velocity": {"method": "difference"}}),
    ("filtered 50 Hz", {"velocity": {"method": "filtered"}}),
    (
        "kalman (const. accel.)",
        {
            "plant": {"counts_per_rev": 1000},
            "velocity": {"method": "kalman", "kalman": {"model": "acceleration"}},
        },
    ),
    (
        "kalman (plant model)",
        {
            "plant": {"counts_per_rev": 1000},
            "velocity": {"method": "kalman", "kalman": {"model": "plant"}},
        },
    ),
]


def c_vel_ns(cfg: config.Config, n: int) -> float:
    """ns per velocity estimate of both joints; the plant model's includes
    its prediction, f_z + g_z tau (fr_vel_model_input), as the tick calls it."""
    lp = params.loop_params(cfg)
    sink = ffi.new("double *")
    return lib.fr_bench_vel(ffi.addressof(lp, "vel"), ffi.addressof(lp, "model"), 1e-3, n, sink)


SU_Q, SU_DQ = [0.4, 2.6], [1.5, 4.0]  # mid-swing: the energy term, PFL, saturation


def c_swingup_ns(cfg: config.Config, n: int) -> float:
    lp = params.loop_params(cfg)
    sink = ffi.new("double *")
    return lib.fr_bench_swingup(
        ffi.addressof(lp, "model"),
        ffi.addressof(lp, "su"),
        ffi.new("double[2]", SU_Q),
        ffi.new("double[2]", SU_DQ),
        n,
        sink,
    )


def numpy_swingup_ns(cfg: config.Config, n: int) -> float:
    g = npref_swingup.Gains.from_config(cfg)
    held = npref_swingup.HeldEnergy()
    th, be = params.theta(cfg), cfg.model.beta
    t0 = time.perf_counter_ns()
    for i in range(n):
        dq = [SU_DQ[0], SU_DQ[1] if i & 64 else -SU_DQ[1]]
        npref_swingup.law(th, be, g, held, npref_swingup.PUMP, SU_Q, dq)
    return (time.perf_counter_ns() - t0) / n


def best(f, repeat: int) -> float:
    return min(f() for _ in range(repeat))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="repetitions; the best is shown")
    ap.add_argument(
        "--numpy-loop-seconds",
        type=float,
        default=15.0,
        help="length of the numpy closed loop (15 s = the paper's)",
    )
    a = ap.parse_args()

    print(f"{'':28} {'C core':>14} {'numpy':>14} {'ratio':>8}   target (C)")
    plant_c = best(lambda: c_plant_ns(config.validate({}), 200_000), a.repeat)
    plant_np = best(lambda: numpy_plant_ns(2_000), max(1, a.repeat // 2))
    print(
        f"{'plant tick (RK4, 10 sub)':28} {plant_c:11.0f} ns {plant_np:11.0f} ns "
        f"{plant_np / plant_c:7.0f}x   <= 2000 ns"
    )
    for kind in ("fl", "pid", "ot"):
        path = CONFIGS / f"{kind}-fast.yaml"
        cfg = config.load_config(path)
        c_ns = best(lambda: c_ctrl_ns(cfg, 2_000_000), a.repeat)
        np_ns = best(lambda: numpy_ctrl_ns(kind, 20_000), max(1, a.repeat // 2))
        print(
            f"{'tau_' + kind + ' step':28} {c_ns:11.1f} ns {np_ns:11.0f} ns "
            f"{np_ns / c_ns:7.0f}x   <= 200 ns"
        )
    vel_ns = {}
    for label, sets in VELOCITY_METHODS:
        cfg = config.validate(dict(sets))
        vel_ns[label] = best(lambda: c_vel_ns(cfg, 2_000_000), a.repeat)
    ref = vel_ns["eq. (60)"]
    for label, ns in vel_ns.items():
        print(
            f"{'vel. ' + label:28} {ns:11.1f} ns {'':>14} {ns / ref:7.2f}x   "
            f"{'<= 60 ns' if 'kalman' in label else ''}  (ratio: to eq. (60), same run)"
        )
    su_cfg = config.load_config(CONFIGS / "fl-fast.yaml", ["arming.mode=swing_up"])
    su_c = best(lambda: c_swingup_ns(su_cfg, 2_000_000), a.repeat)
    su_np = best(lambda: numpy_swingup_ns(su_cfg, 20_000), max(1, a.repeat // 2))
    print(f"{'swing-up step':28} {su_c:11.1f} ns {su_np:11.0f} ns {su_np / su_c:7.0f}x   <= 150 ns")
    for kind in ("fl", "pid", "ot"):
        cfg = config.load_config(CONFIGS / f"{kind}-fast.yaml")
        walls = [experiment.free_run(cfg).sim_wall_s for _ in range(a.repeat)]
        c_wall = min(walls)
        dur = a.numpy_loop_seconds
        t0 = time.perf_counter()
        npref.run_closed_loop(kind, duration=dur, omega=2.5, counts_per_rev=4000)
        np_wall = (time.perf_counter() - t0) * 15.0 / dur
        print(
            f"{kind + '-fast 15 s loop':28} {c_wall * 1e3:11.1f} ms {np_wall * 1e3:11.0f} ms "
            f"{np_wall / c_wall:7.0f}x   <= 30 ms  "
            f"(C: {15.0 / c_wall:.0f}x real time, median {statistics.median(walls) * 1e3:.1f} ms;"
            f" numpy: {15.0 / np_wall:.1f}x real time)"
        )


if __name__ == "__main__":
    main()
