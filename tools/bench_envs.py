#!/usr/bin/env python3
"""Environment steps per second: furuta_rt.envs' C vector environment (64
environments) beside Gymnasium's Pendulum-v1 and MuJoCo's InvertedPendulum-v5,
each in SyncVectorEnv with 64 copies, measured in the same run on one core.

Ours runs at each one's control period (Pendulum-v1: dt = 0.05 s, our
SwingUp; InvertedPendulum-v5: 0.04 s, our Balance), integrating the plant at
the 1 ms tick with RK4 (plant.substeps = 1: the accuracy figures are printed
too).  Every environment takes uniform random actions (seeded) and resets
when its episode ends, so each side pays for its resets.

All times are this thread's CPU time (time.thread_time).  Also: the Python share of one vector step (the time outside the C calls,
against the time in them, at 64 environments), and a single environment's
step against the C time of its ticks.

    pip install mujoco imageio   # InvertedPendulum-v5 (for this benchmark only)
    nice -n 10 python tools/bench_envs.py [--steps 400] [--rounds 3]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Dict, Tuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import gymnasium as gym

import furuta_rt.envs  # noqa: F401
from furuta_rt.core import ffi, lib

N = 64
#: CPU time of this thread: the machine is shared, and wall time would count
#: the other processes' turns against whichever side was running
CLOCK = time.thread_time
ROOT = Path(__file__).resolve().parent.parent


def rate(venv: Any, steps: int, seed: int = 0) -> float:
    """Env steps per CPU second of ``steps`` vector steps of random actions."""
    venv.action_space.seed(seed)
    acts = [venv.action_space.sample() for _ in range(steps)]
    venv.reset(seed=seed)
    for a in acts[:20]:  # warm up
        venv.step(a)
    t0 = CLOCK()
    for a in acts:
        venv.step(a)
    return venv.num_envs * steps / (CLOCK() - t0)


class _TimedLib:
    """lib with the vector env's C entry points timed (CPU time of this
    thread): what a run spends inside C, measured in the run itself."""

    TIMED = (
        "fr_venv_step_auto",
        "fr_venv_step",
        "fr_venv_reset",
        "fr_venv_reset_many",
        "fr_venv_reset_drawn",
    )

    def __init__(self) -> None:
        self.c = 0.0

    def __getattr__(self, name: str) -> Any:
        fn = getattr(lib, name)
        if name not in self.TIMED:
            return fn

        def timed(*a: Any) -> Any:
            t0 = CLOCK()
            try:
                return fn(*a)
            finally:
                self.c += CLOCK() - t0

        return timed


def python_share(
    env_id: str, period: float, steps: int, rounds: int, zero: bool = False
) -> Tuple[float, float]:
    """(C time, time outside C) per vector step at 64 environments: the run
    through VectorEnv.step, the time inside its C calls counted as they are
    made (_TimedLib), the rest being Python's (the timer's own calls
    included, against Python).  The round with the least total time counts
    (a shared machine).

    Not a replay of the C calls from prepared buffers (the way before): the
    one-call autoreset draws the new starts in C from the environments' own
    generators, which a replay handed the drawn starts does not, so the
    replay's C was cheaper than the run's and the difference, charged to
    Python, was 12.9 % for Balance where the time outside C is 5 %."""
    from furuta_rt.envs import engine as engine_mod

    venv = gym.make_vec(
        env_id, num_envs=N, vectorization_mode="vector_entry_point", control_period_s=period
    )
    venv.action_space.seed(1)
    acts = [venv.action_space.sample() * (0.0 if zero else 1.0) for _ in range(steps)]
    timed = _TimedLib()
    best = (float("inf"), 0.0)
    engine_mod.lib = timed
    try:
        for _ in range(rounds):
            venv.reset(seed=1)
            timed.c = 0.0
            t0 = CLOCK()
            for a in acts:
                venv.step(a)
            full = CLOCK() - t0
            if full < best[0]:
                best = (full, timed.c)
    finally:
        engine_mod.lib = lib
    full, c = best
    return c / steps, (full - c) / steps


class _NoStep:
    """lib with fr_venv_step a no-op: what a vector step costs in Python."""

    def __getattr__(self, name: str) -> Any:
        return getattr(lib, name)

    def fr_venv_step(self, *a: Any) -> int:
        return 0

    def fr_venv_reset_many(self, *a: Any) -> int:
        return 0

    #: how many environments the one-call step says it reset (python_alone
    #: sets it, and the indexes 0..resets-1 once)
    resets = 0

    def fr_venv_step_auto(
        self, v: Any, act: Any, needs: Any, scratch: Any, idx: Any, m: Any, *rest: Any
    ) -> int:
        m[0] = self.resets
        return 0


def resets_per_step(env_id: str, period: float, steps: int) -> float:
    """How many environments a vector step of random actions resets."""
    venv = gym.make_vec(
        env_id, num_envs=N, vectorization_mode="vector_entry_point", control_period_s=period
    )
    venv.action_space.seed(1)
    venv.reset(seed=1)
    n = 0
    for _ in range(steps):
        n += int(venv.unwrapped._needs_reset.sum())
        venv.step(venv.action_space.sample())
    return n / steps


def python_alone(env_id: str, period: float, steps: int, rounds: int, resets: int = 0) -> float:
    """CPU time of a vector step with its C calls no-ops; ``resets``
    environments reset in each step (none: no episode ends)."""
    from furuta_rt.envs import engine as engine_mod

    venv = gym.make_vec(
        env_id, num_envs=N, vectorization_mode="vector_entry_point", control_period_s=period
    )
    venv.reset(seed=1)
    a = np.zeros((N, 1), dtype=np.float32)
    stub = _NoStep()
    stub.resets = resets
    venv.unwrapped.engine.reset_idx[:resets] = np.arange(resets)
    engine_mod.lib = stub
    try:
        times = []
        raw = venv.unwrapped
        for _ in range(rounds):
            t0 = CLOCK()
            for _ in range(steps):
                raw._needs_reset[:resets] = True
                venv.step(a)
            times.append(CLOCK() - t0)
    finally:
        engine_mod.lib = lib
    return min(times) / steps


def single_step(period: float, steps: int) -> Dict[str, float]:
    """A single env's step against the C call of its ticks alone (ArmTracking
    with a zero action: no episode ends in the measurement)."""
    kw = dict(control_period_s=period, episode_s=1e4, record=False)
    env = gym.make("FurutaRT/ArmTracking-v0", **kw)
    raw = env.unwrapped
    a = np.zeros(1, dtype=np.float32)
    out: Dict[str, float] = {}
    for name, e in (("gym.make", env), ("unwrapped", raw)):
        e.reset(seed=0)
        for _ in range(50):
            e.step(a)
        t0 = CLOCK()
        for _ in range(steps):
            e.step(a)
        out[name] = (CLOCK() - t0) / steps
    raw.reset(seed=0)
    eng = raw.engine
    t0 = CLOCK()
    for _ in range(steps):
        lib.fr_venv_step(eng._v, eng._act_c, ffi.NULL, eng._out_c, ffi.NULL)
    out["c"] = (CLOCK() - t0) / steps
    return out


def accuracy() -> str:
    """The paper's fl-fast run at RK4 1 and 2 substeps against 10, exact encoders."""
    from furuta_rt.config import load_config
    from furuta_rt.engine import experiment

    res = {}
    for sub in (1, 2, 10):
        cfg = load_config(
            ROOT / "configs/paper/fl-fast.yaml",
            [f"plant.substeps={sub}", "plant.counts_per_rev=0"],
        )
        res[sub] = experiment.free_run(cfg)
    lines = []
    for sub in (1, 2):
        dm = abs(res[sub].indexes["mav_e"] - res[10].indexes["mav_e"])
        dq = float(np.max(np.abs(res[sub].records["q2"] - res[10].records["q2"])))
        lines.append(
            f"RK4 {sub} substep(s) per 1 ms tick against 10 (fl-fast, exact encoders): "
            f"MAV{{e}} differs by {dm:.1e} rad, q2 by at most {dq:.1e} rad "
            f"(one encoder count: {2 * np.pi / 4000:.1e} rad)"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400, help="vector steps per measurement")
    ap.add_argument("--rounds", type=int, default=3, help="best of this many")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    print(accuracy())
    print()
    rows = []
    for ref_id, ours_id, period in (
        ("Pendulum-v1", "FurutaRT/SwingUp-v0", 0.05),
        ("InvertedPendulum-v5", "FurutaRT/Balance-v0", 0.04),
    ):
        ref = gym.make_vec(ref_id, num_envs=N, vectorization_mode="sync")
        ours = gym.make_vec(
            ours_id, num_envs=N, vectorization_mode="vector_entry_point", control_period_s=period
        )
        r_ref, r_ours = 0.0, 0.0
        for _ in range(args.rounds):  # alternated, the best of each
            r_ref = max(r_ref, rate(ref, args.steps))
            r_ours = max(r_ours, rate(ours, args.steps))
        rows.append((ref_id, ours_id, period, r_ref, r_ours))
        ref.close()
        ours.close()
    print(f"{'':42s}{'env steps/s':>14s}")
    for ref_id, ours_id, period, r_ref, r_ours in rows:
        target = 1.5 if ref_id == "Pendulum-v1" else 3.0
        print(f"{ref_id + ', SyncVectorEnv x64':42s}{r_ref:14,.0f}")
        print(
            f"{ours_id + f' x{N}, {period:g} s':42s}{r_ours:14,.0f}"
            f"   {r_ours / r_ref:.2f}x (target >= {target}x)"
        )
    print()
    for env_id, period, zero in (
        ("FurutaRT/ArmTracking-v0", 0.05, True),
        ("FurutaRT/ArmTracking-v0", 0.04, True),
        ("FurutaRT/SwingUp-v0", 0.05, False),
        ("FurutaRT/Balance-v0", 0.04, False),
    ):
        c, py = python_share(env_id, period, args.steps, args.rounds, zero)
        if zero:
            py = python_alone(env_id, period, 5 * args.steps, args.rounds)
            what = "zero action, no episode ends; Python: the step with its C call a no-op"
        else:
            what = (
                "random actions with their autoresets; Python: the run less the time in its C calls"
            )
        print(
            f"{env_id} x{N}, {period:g} s ({what}):\n    C {c * 1e6:.0f} us a vector step, "
            f"Python {py * 1e6:.0f} us ({100 * py / c:.1f} % of C; target <= 10 %)"
        )
        if not zero:
            m = resets_per_step(env_id, period, args.steps)
            py = python_alone(env_id, period, 5 * args.steps, args.rounds, int(round(m)))
            print(
                f"    the same Python alone (C calls no-ops, {round(m)} resets a step, as the "
                f"run's {m:.1f}): {py * 1e6:.0f} us ({100 * py / c:.1f} % of C)"
            )
    for period in (0.001, 0.01):
        s = single_step(period, 20 * args.steps)
        print(
            f"single env, {period:g} s ({round(period / 0.001)} ticks): C {s['c'] * 1e6:.2f} us, "
            f"env.step unwrapped {s['unwrapped'] * 1e6:.2f} us (+{(s['unwrapped'] - s['c']) * 1e6:.2f}), "
            f"through gym.make's wrappers {s['gym.make'] * 1e6:.2f} us "
            f"(+{(s['gym.make'] - s['c']) * 1e6:.2f}; target <= +5 us)"
        )


if __name__ == "__main__":
    main()
