#!/usr/bin/env python3
"""Swing-up trials on the simulated rig (issue 14's acceptance): fl-fast from
hanging at rest with random offsets (|q2 - pi| <= 0.1 rad, |q1| <= 0.2 rad),
1000 counts/rev, the 50 Hz filtered velocity, and plant.model off by up to
+-15 % per theta, one seed per row.  Free-run (deterministic).

    .venv/bin/python tools/swingup_trials.py [--perturb uniform|extreme|none]
        [--seeds 20] [--set KEY=VALUE ...] [--tau-sweep 1.0,1.5,2.0]

Per seed: caught, time to catch, max |q1| and |tau| while swinging, whether
the 15 s experiment then ran without a trip, and the same experiment with
fl-fast alone started upright at rest on the same plant (its own baseline).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import List

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from furuta_rt import config
from furuta_rt.engine import experiment, swingup

FL_FAST = ROOT / "configs" / "paper" / "fl-fast.yaml"
RIG = ["plant.counts_per_rev=1000", "velocity.method=filtered", "velocity.cutoff_hz=50"]


def plant_sets(seed: int, perturb: str) -> tuple:
    rng = np.random.default_rng(seed)
    start = [
        f"plant.initial_state.q2_rad={math.pi + rng.uniform(-0.1, 0.1)!r}",
        f"plant.initial_state.q1_rad={rng.uniform(-0.2, 0.2)!r}",
    ]
    model = []
    for i in range(9):
        f = 1.0 + 0.15 * (
            rng.uniform(-1, 1) if perturb != "extreme" else float(rng.choice([-1, 1]))
        )
        if perturb != "none":
            model.append(f"plant.model.theta{i + 1}={config.THETA_PAPER[i] * f!r}")
    return start, model


def trial(seed: int, perturb: str, extra: List[str]) -> dict:
    start, model = plant_sets(seed, perturb)
    cfg = config.load_config(FL_FAST, [*RIG, "arming.mode=swing_up", *start, *model, *extra])
    res = experiment.free_run(cfg)
    s = swingup.summary(cfg, res.records)
    s["ran"] = res.state != "TRIPPED" and float(res.records["t"].max()) >= 15.0 - 1e-9
    s["trip"] = res.trip_cause
    alone = experiment.free_run(config.load_config(FL_FAST, [*RIG, "reference.ramp_s=2", *model]))
    s["alone_ran"] = alone.state != "TRIPPED"
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--perturb", choices=("uniform", "extreme", "none"), default="uniform")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument("--tau-sweep", default="", help="comma-separated swing_up.tau_max_nm values")
    a = ap.parse_args()
    if a.tau_sweep:
        print(f"{'tau_max_nm':>10} {'caught<=10s':>12} {'t mean':>7} {'t max':>7} {'|q1| max':>9}")
        for tau in [float(x) for x in a.tau_sweep.split(",")]:
            rows = [
                trial(s, a.perturb, [*a.sets, f"swing_up.tau_max_nm={tau}"]) for s in range(a.seeds)
            ]
            ok = [r for r in rows if r["caught"] and r["time_to_catch_s"] <= 10]
            ts = [r["time_to_catch_s"] for r in ok]
            print(
                f"{tau:10.2f} {len(ok):>9}/{a.seeds} {np.mean(ts) if ts else math.nan:7.2f} "
                f"{max(ts) if ts else math.nan:7.2f} "
                f"{max(r['q1_max_rad'] for r in rows if r['q1_max_rad'] is not None):9.2f}"
            )
        return
    print(
        f"{'seed':>4} {'caught':>6} {'t_catch':>8} {'|q1|max':>8} {'|tau|max':>8} "
        f"{'15 s ran':>8} {'fl alone':>8}"
    )
    rows = []
    for seed in range(a.seeds):
        r = trial(seed, a.perturb, a.sets)
        rows.append(r)
        t = r["time_to_catch_s"]
        print(
            f"{seed:4d} {str(r['caught']):>6} {t if t is not None else math.nan:8.2f} "
            f"{r['q1_max_rad']:8.2f} {r['tau_max_nm']:8.2f} {str(r['ran']):>8} "
            f"{str(r['alone_ran']):>8}"
        )
    ok = [
        r
        for r in rows
        if r["caught"]
        and r["time_to_catch_s"] <= 10
        and r["q1_max_rad"] <= math.pi
        and r["tau_max_nm"] <= 2.0 + 1e-12
    ]
    ts = [r["time_to_catch_s"] for r in ok]
    print(
        f"caught within 10 s inside the travel and torque: {len(ok)}/{len(rows)} "
        f"(time to catch mean {np.mean(ts):.2f} s, max {max(ts):.2f} s; max |q1| "
        f"{max(r['q1_max_rad'] for r in ok):.2f} rad)"
    )
    print(
        f"15 s experiment ran after the catch: {sum(r['ran'] for r in rows)}/{len(rows)}; "
        f"fl-fast alone from upright on the same plants: "
        f"{sum(r['alone_ran'] for r in rows)}/{len(rows)}"
    )


if __name__ == "__main__":
    main()
