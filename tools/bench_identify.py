"""Benchmark of `furuta-rt identify`: the CPU time of the fit of two 20 s
runs (the acceptance asks for <= 5 s after the runs), beside references
measured in the same process (the two C free-runs that produced the data,
and the independent numpy fit of tests/npref_identify.py), and what the
identified model does for tau_fl on the perturbed rig, beside the true
theta and Table I's.

    .venv/bin/python tools/bench_identify.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from furuta_rt import config
from furuta_rt.config import THETA_PAPER  # noqa: E402
from furuta_rt.engine import experiment
from furuta_rt.study import identify

PERTURB = [1.25, 0.75, 1.2, 0.8, 1.3, 0.7, 1.3, 1.25, 0.75]
TRUE = [t * p for t, p in zip(THETA_PAPER, PERTURB)]
RIG = ["plant.counts_per_rev=1000"] + [f"plant.model.theta{i + 1}={TRUE[i]}" for i in range(9)]
FL_FAST = ROOT / "configs" / "paper" / "fl-fast.yaml"


def main() -> None:
    from oracle import npref_identify

    cfg = config.load_config(FL_FAST, RIG)
    c0 = time.process_time()
    runs = [identify.run_excitation(identify.excitation_config(cfg, v)) for v in (0, 1)]
    c_runs = time.process_time() - c0
    c0 = time.process_time()
    res = identify.identify_runs(runs[0], runs[1], cfg)
    c_fit = time.process_time() - c0
    ic = cfg.identify
    c0 = time.process_time()
    X, y = npref_identify.regressor(
        runs[0].q1,
        runs[0].q2,
        runs[0].tau,
        1e-3,
        100.0,
        ic.smooth_hz,
        ic.filter_lambda_1_s,
        ic.drop_s,
    )
    npref_identify.fit(X, y)
    c_np = time.process_time() - c0
    print(
        f"identification of two {ic.duration_s:g} s runs: {c_fit:.3f} s CPU (acceptance "
        f"<= 5 s); the two C free-runs {c_runs:.3f} s; numpy reference fit of one run "
        f"{c_np:.3f} s"
    )
    print(identify.table(res, TRUE))
    print(f"cond {res.cond:.1f}, validation {res.validation}")
    for name, th in (
        ("true theta", TRUE),
        ("identified", res.theta),
        ("Table I (wrong model)", None),
    ):
        sets = [f"model.theta{i + 1}={th[i]}" for i in range(9)] if th else []
        r = experiment.free_run(config.load_config(FL_FAST, [*RIG, *sets]))
        print(
            f"fl-fast on the perturbed rig, {name:22}: MAV{{e}} {r.indexes['mav_e']:.4f} rad "
            f"({r.state})"
        )


if __name__ == "__main__":
    main()
