#!/usr/bin/env python3
"""The comparison of issue 23: LQR, LQG and MPC beside the paper's three
controllers on the paper's experiments, a tune box for Q/R under tau_fl's
torque budget, and a +-15 % plant box.  Free-runs of the simulated rig;
prints markdown tables (docs/findings.md quotes them).

    .venv/bin/python tools/design_compare.py [--part table|tune|box|bound|all] [--plants 20]

Rows: pid, ot, fl as configs/paper ships them (eq. 60's difference
estimate); fl+kalman: tau_fl with the Kalman estimate; lqr with eq. (60);
lqg = lqr with velocity.method kalman; mpc with the Kalman estimate, N = 20
moves of one period and |tau| <= 2 N*m (the schema's defaults); mpc-200ms
the same with each move held 10 periods (a 200 ms horizon).  Q = diag(20,
60, 1, 1), R = 1 (the design configs') unless the tune box says otherwise.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
from typing import Dict, List, Sequence

import numpy as np

from furuta_rt import config
from furuta_rt.engine import checks, experiment

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "configs" / "paper"

KINDS: Dict[str, List[str]] = {
    "pid": [],
    "ot": [],
    "fl": [],
    "fl+kalman": ["velocity.method=kalman"],
    "lqr": ["controller.kind=lqr"],
    "lqg": ["controller.kind=lqr", "velocity.method=kalman"],
    "mpc": ["controller.kind=mpc", "velocity.method=kalman"],
    "mpc-200ms": [
        "controller.kind=mpc",
        "velocity.method=kalman",
        "controller.mpc.block=10",
        "controller.mpc.tol_nm=1e-5",
        "controller.mpc.max_iter=300",
    ],
}


def cfg_of(kind: str, traj: str, counts: int, extra: Sequence[str] = ()) -> config.Config:
    base = PAPER / f"{kind if kind in ('pid', 'ot') else 'fl'}-{traj}.yaml"
    cfg = config.load_config(base, [*KINDS[kind], f"plant.counts_per_rev={counts}", *extra])
    checks.require_valid(cfg)
    return cfg


def run(cfg: config.Config) -> dict:
    r = experiment.free_run(cfg)
    s = experiment.summary(r)
    rec = r.records
    t1, t2 = cfg.experiment.window_s
    w = (rec["t"] >= t1) & (rec["t"] <= t2)
    return {
        "mav_e": s["mav_e"],
        "rms_e": s["rms_e"],
        "rms_tau": s["rms_tau"],
        "peak_tau": float(np.abs(rec["tau"][w]).max()) if w.any() else float("nan"),
        "state": s["state"],
    }


def table() -> None:
    print(
        "| trajectory | encoder | controller | MAV{e} rad | RMS{e} rad | RMS{τ} N·m | peak τ N·m | end |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for traj in ("slow", "fast"):
        for counts in (0, 1000):
            for kind in KINDS:
                m = run(cfg_of(kind, traj, counts))
                enc = "exact" if counts == 0 else f"{counts} counts/rev"
                print(
                    f"| {traj} | {enc} | {kind} | {m['mav_e']:.4f} | {m['rms_e']:.4f} | "
                    f"{m['rms_tau']:.4f} | {m['peak_tau']:.3f} | {m['state']} |"
                )


def tune(traj: str = "fast", counts: int = 1000) -> None:
    fl = run(cfg_of("fl", traj, counts))
    flk = run(cfg_of("fl+kalman", traj, counts))
    budget = flk["rms_tau"]
    print(
        f"tune box, {traj} at {counts} counts/rev: the LQG's Q = diag(q1, q2, q3, 1), R = r, "
        f"under tau_fl's RMS{{τ}} with the same Kalman estimate, {budget:.4f} N·m "
        f"(tau_fl: MAV{{e}} {flk['mav_e']:.4f} rad; with eq. (60) {fl['mav_e']:.4f} rad at "
        f"{fl['rms_tau']:.4f} N·m)"
    )
    rows = []
    grid = itertools.product((20, 80, 320, 1280), (15, 60, 240), (0.25, 1, 4), (0.25, 1, 4))
    for q1, q2, q3, r in grid:
        q = [q1, q2, q3, 1.0]
        cfg = cfg_of(
            "lqg", traj, counts, [f"controller.lqr.q={json.dumps(q)}", f"controller.lqr.r={r}"]
        )
        rows.append((q, r, run(cfg)))
    done = [x for x in rows if x[2]["state"] == "COMPLETED"]
    ok = [x for x in done if x[2]["rms_tau"] <= budget]
    print(f"  {len(rows)} points, {len(done)} completed, {len(ok)} of them within the budget")
    ok.sort(key=lambda x: x[2]["mav_e"])
    print("| Q diagonal | R | MAV{e} rad | RMS{e} rad | RMS{τ} N·m | peak τ N·m |")
    print("|---|---|---|---|---|---|")
    for q, r, m in ok[:5]:
        print(
            f"| {q} | {r} | {m['mav_e']:.4f} | {m['rms_e']:.4f} | {m['rms_tau']:.4f} | {m['peak_tau']:.3f} |"
        )
    best = min(done, key=lambda x: x[2]["mav_e"])
    print(
        f"  best MAV{{e}} regardless of torque: {best[2]['mav_e']:.4f} rad at "
        f"{best[2]['rms_tau']:.4f} N·m (Q = {best[0]}, R = {best[1]})"
    )


def box(plants: int, traj: str = "fast", counts: int = 1000) -> None:
    rng = np.random.default_rng(15)
    factors = [rng.uniform(0.85, 1.15, 9) for _ in range(plants)]
    print(
        f"+-15 % plant box ({plants} plants, every theta of plant.model uniform in "
        f"[0.85, 1.15] x Table I, seeded), {traj} at {counts} counts/rev:"
    )
    print("| controller | completed | median MAV{e} rad | worst MAV{e} rad | median RMS{τ} N·m |")
    print("|---|---|---|---|---|")
    nominal = config.model_theta(config.load_config(PAPER / "fl-fast.yaml"))
    for kind in KINDS:
        res = []
        for f in factors:
            sets = [f"plant.model.theta{i + 1}={nominal[i] * float(x)!r}" for i, x in enumerate(f)]
            res.append(run(cfg_of(kind, traj, counts, sets)))
        done = [m for m in res if m["state"] == "COMPLETED"]
        mav = [m["mav_e"] for m in done]
        tau = [m["rms_tau"] for m in done]
        print(
            f"| {kind} | {len(done)}/{len(res)} | {np.median(mav) if mav else float('nan'):.4f} | "
            f"{max(mav) if mav else float('nan'):.4f} | {np.median(tau) if tau else float('nan'):.4f} |"
        )


def bound(traj: str = "fast", counts: int = 1000) -> None:
    """The torque bound: the LQG clamped by safety.tau_max_nm against the MPC
    planning with the same bound (horizon 20 ms and 200 ms), on the
    trajectory and from a lean at rest."""
    print(
        f"a torque bound X: the LQG clamped at X (safety.tau_max_nm) against the MPC with "
        f"tau_max_nm = X, {traj} at {counts} counts/rev, Kalman estimate"
    )
    print(
        "| X N·m | LQG MAV{e} rad | MPC 20 ms MAV{e} rad | MPC 200 ms MAV{e} rad | 200 ms: iterations p99/max, fall-backs |"
    )
    print("|---|---|---|---|---|")

    def mav(m: dict) -> str:
        return f"{m['mav_e']:.4f}" if m["state"] == "COMPLETED" else m["state"]

    for X in (0.3, 0.4, 0.5, 0.75, 1.0, 2.0):
        lq = run(cfg_of("lqg", traj, counts, [f"safety.tau_max_nm={X}"]))
        b = [f"safety.tau_max_nm={X}", f"controller.mpc.tau_max_nm={X}"]
        m1 = run(cfg_of("mpc", traj, counts, b))
        c = cfg_of("mpc-200ms", traj, counts, b)
        r = experiment.free_run(c)
        s = experiment.summary(r)
        on = r.records["state"] == 1
        it = r.records["solve_iters"][on]
        fb = int(r.records["solve_fallbacks"][-1])
        m2 = {"mav_e": s["mav_e"], "state": s["state"]}
        print(
            f"| {X} | {mav(lq)} | {mav(m1)} | {mav(m2)} | {np.percentile(it, 99):.0f}/{it.max()}, {fb} |"
        )
    print("\nfrom a lean q2(0) at rest, constant reference, 4 s, at the bound X:")
    print("| X N·m | q2(0) rad | LQG | MPC 20 ms | MPC 200 ms |")
    print("|---|---|---|---|---|")
    for X in (0.25, 0.5, 1.0):
        for q20 in (0.1, 0.2, 0.3):
            sets = [
                f"safety.tau_max_nm={X}",
                "reference.shape=constant",
                "experiment.duration_s=4",
                "experiment.window_s=[3, 4]",
                f"plant.initial_state.q2_rad={q20}",
                "arming.catch_q2_rad=0.35",
                "safety.q2_limit_rad=0.7",
            ]
            lq = run(cfg_of("lqg", traj, counts, sets))
            mb = [*sets, f"controller.mpc.tau_max_nm={X}"]
            m1 = run(cfg_of("mpc", traj, counts, mb))
            m2 = run(cfg_of("mpc-200ms", traj, counts, mb))
            print(f"| {X} | {q20} | {lq['state']} | {m1['state']} | {m2['state']} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--part", choices=("table", "tune", "box", "bound", "all"), default="all")
    ap.add_argument("--plants", type=int, default=20)
    a = ap.parse_args()
    if a.part in ("table", "all"):
        table()
    if a.part in ("tune", "all"):
        tune()
    if a.part in ("box", "all"):
        box(a.plants)
    if a.part in ("bound", "all"):
        bound()


if __name__ == "__main__":
    main()
