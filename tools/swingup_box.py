#!/usr/bin/env python3
"""The swing-up map of issue 24 (docs/swing-up.md): the spec of one
`furuta-rt sweep` over the +-15 % box of theta1..theta9, and the table of
its results per controller's model and velocity estimate.

    .venv/bin/python tools/swingup_box.py spec [--samples 1000] [--corners-only N]
        [--every N] [--starts 5] > configs/sweeps/swingup-box.yaml
    nice -n 10 furuta-rt sweep --config configs/paper/fl-fast.yaml \
        --spec configs/sweeps/swingup-box.yaml --out runs/swingup-box --no-plots
    .venv/bin/python tools/swingup_box.py table runs/swingup-box/results.csv

The box: every theta_i of the simulated rig at (1 +- 0.15) Table I's (the
512 corners) and `--samples` seeded uniform draws inside it; each rig twice,
the controller's model Table I's ("table") or the rig's own ("identified");
crossed with the velocity estimates and 5 seeded hanging starts.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Dict, List, Optional, Sequence

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from furuta_rt.config import THETA_PAPER  # noqa: E402

BOX = 0.15
#: the issue's bound on a re-catch after a push's fall (s)
RECATCH_S = 5.0
SEED = 24
#: the rig of the issue, the sweep's common settings
SET = {
    "arming.mode": "swing_up",
    "plant.counts_per_rev": 1000,
    # RK4 at 0.2 ms (the paper configs take 0.1 ms): the map in half the time
    "plant.substeps": 5,
    "velocity.cutoff_hz": 50.0,
    "swing_up.tau_max_nm": 2.0,
    "swing_up.timeout_s": 10.0,
    "safety.on_q2_limit": "swing_up",
    # 1 s of tracking, the push, then 5 s to re-catch a fall up to 6.5 s
    # after the catch: a fall the tracking controller lets happen late (not
    # the push's own, but the first after it) is watched for its 5 s too,
    # where a 6.5 s run ended on 145 of them unwatched (docs/swing-up.md)
    "experiment.duration_s": 11.5,
    "experiment.window_s": [0.0, 11.5],
    "plant.push.after_catch_s": 1.0,
    "plant.push.tau_nm": 0.4,
    "plant.push.duration_s": 0.1,
}


def factors(samples: int, seed: int = SEED) -> List[List[float]]:
    """The 512 corners, then the seeded uniform draws (factors of Table I)."""
    corners = [list(c) for c in itertools.product([1.0 - BOX, 1.0 + BOX], repeat=9)]
    rng = np.random.default_rng(seed)
    draws = (1.0 + BOX * rng.uniform(-1.0, 1.0, size=(samples, 9))).tolist()
    return corners + draws


def spec(
    samples: int,
    methods: Sequence[str],
    corners_only: int = 0,
    taus: Sequence[float] = (),
    every: int = 1,
    starts: int = 5,
) -> Dict[str, object]:
    """The map's spec; ``taus``: an axis over swing_up.tau_max_nm; ``every``:
    every n-th rig only (the torque map); ``starts``: hanging starts per
    point (5 in the map; fewer for a quick subset)."""
    fs = factors(samples)
    if corners_only:
        fs = fs[:corners_only]
    fs = fs[::every]
    zip_: Dict[str, List[float]] = {f"model.theta{i + 1}": [] for i in range(9)}
    zip_.update({f"plant.model.theta{i + 1}": [] for i in range(9)})
    zip_["safety.q2_limit_rad"] = []
    for identified in (False, True):
        for f in fs:
            for i in range(9):
                rig = float(THETA_PAPER[i] * f[i])
                zip_[f"plant.model.theta{i + 1}"].append(rig)
                zip_[f"model.theta{i + 1}"].append(rig if identified else float(THETA_PAPER[i]))
            # the operator's q2 limit: fl-fast's 0.5 rad, inside tau_fl's region
            # arccos(theta4/theta3) of the controller's model (a config check)
            th3, th4 = zip_["model.theta3"][-1], zip_["model.theta4"][-1]
            zip_["safety.q2_limit_rad"].append(round(min(0.5, 0.9 * math.acos(th4 / th3)), 4))
    return {
        "set": {k: v for k, v in SET.items() if not (taus and k == "swing_up.tau_max_nm")},
        "axes": {
            **({"swing_up.tau_max_nm": [float(t) for t in taus]} if taus else {}),
            "velocity.method": list(methods),
        },
        "zip": zip_,
        "samples": starts,
        "seed": SEED,
        "random": {
            "plant.initial_state.q1_rad": {"uniform": [-0.2, 0.2]},
            "plant.initial_state.q2_rad": {"uniform": [math.pi - 0.1, math.pi + 0.1]},
        },
        "lanes": 8,
    }


def write_spec(d: Dict[str, object]) -> str:
    import yaml

    head = "# " + __doc__.strip().splitlines()[0] + " (written by tools/swingup_box.py)\n"
    return head + yaml.safe_dump(d, sort_keys=False, default_flow_style=None, width=100000)


def num(s: str) -> float:
    try:
        return float(s)
    except ValueError:
        return math.nan


def censored(r: dict, duration_s: float) -> bool:
    """The push's fall came less than RECATCH_S before the run's end and was
    not caught again by then: whether it would have been within RECATCH_S
    was not watched."""
    fell = num(r["swingup.push_fell_t_s"])
    return not math.isfinite(num(r["swingup.recatch_s"])) and fell + RECATCH_S > duration_s + 1e-9


def table(path: Path, duration_s: Optional[float] = None) -> str:
    """The map's table; `duration_s` the runs' experiment.duration_s (the
    spec's, SET's, if not given)."""
    if duration_s is None:
        duration_s = float(SET["experiment.duration_s"])  # type: ignore[arg-type]
    rows = list(csv.DictReader(open(path, newline="")))
    groups: Dict[tuple, List[dict]] = defaultdict(list)
    for r in rows:
        ident = num(r["model.theta1"]) == num(r["plant.model.theta1"]) and (
            num(r["model.theta5"]) == num(r["plant.model.theta5"])
        )
        tau = r.get("swing_up.tau_max_nm", "2.0")
        groups[(tau, "identified" if ident else "Table I", r["velocity.method"])].append(r)
    out = [
        "| tau_max, N·m | controller's model | velocity | runs | caught <= 10 s, |q1| <= pi | "
        "time to catch median / p99 / max, s | max |q1|, rad | pushes re-caught <= 5 s "
        "(of those with 5 s watched) "
        "| re-catch median / max, s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (tau, model, method), rs in sorted(
        groups.items(), key=lambda kv: (float(kv[0][0]), kv[0][1:])
    ):
        err = [r for r in rs if r["error"]]
        ok = [
            r
            for r in rs
            if r.get("swingup.caught") == "True"
            and num(r["swingup.time_to_catch_s"]) <= 10.0
            and num(r["swingup.q1_max_rad"]) <= math.pi
        ]
        t = [num(r["swingup.time_to_catch_s"]) for r in ok]
        q1 = [num(r["swingup.q1_max_rad"]) for r in rs if not r["error"]]
        fell_all = [r for r in rs if math.isfinite(num(r.get("swingup.push_fell_t_s", "")))]
        # a fall the run ended less than 5 s after, not caught again by then,
        # is censored (its 5 s were not watched), not a failure; counted apart
        fell = [r for r in fell_all if not censored(r, duration_s)]
        cens = len(fell_all) - len(fell)
        re = [num(r["swingup.recatch_s"]) for r in fell]
        re_ok = [x for x in re if x <= RECATCH_S]

        def q(v: List[float], p: float) -> str:
            v = [x for x in v if math.isfinite(x)]
            return f"{np.quantile(v, p):.2f}" if v else "-"

        out.append(
            f"| {tau} | {model} | {method} | {len(rs)}{f' ({len(err)} errors)' if err else ''} | "
            f"{len(ok)}/{len(rs)} ({100 * len(ok) / len(rs):.2f} %) | "
            f"{q(t, 0.5)} / {q(t, 0.99)} / {q(t, 1)} | {q(q1, 1)} | "
            f"{len(re_ok)}/{len(fell)} ({100 * len(re_ok) / max(1, len(fell)):.2f} %)"
            f"{f', {cens} censored' if cens else ''} | "
            f"{q(re, 0.5)} / {q(re, 1)} |"
        )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("spec")
    s.add_argument("--samples", type=int, default=1000)
    s.add_argument("--corners-only", type=int, default=0, help="only the first N rigs")
    s.add_argument("--methods", default="filtered,kalman")
    s.add_argument("--taus", default="", help="comma-separated swing_up.tau_max_nm axis")
    s.add_argument("--every", type=int, default=1, help="every n-th rig only")
    s.add_argument("--starts", type=int, default=5, help="hanging starts per point")
    t = sub.add_parser("table")
    t.add_argument("csv", type=Path)
    t.add_argument(
        "--duration", type=float, default=None,
        help="the runs' experiment.duration_s, s (default: the spec's)",
    )  # fmt: skip
    a = ap.parse_args()
    if a.cmd == "spec":
        taus = [float(t) for t in a.taus.split(",") if t]
        d = spec(a.samples, a.methods.split(","), a.corners_only, taus, a.every, a.starts)
        sys.stdout.write(write_spec(d))
    else:
        print(table(a.csv, a.duration))


if __name__ == "__main__":
    main()
