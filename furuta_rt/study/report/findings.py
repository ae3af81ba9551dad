"""The analysis block of the report: the tuning checks, pole placement and
ultimate-bound estimates of the paper's configurations."""

from __future__ import annotations

from typing import Any, Dict, Mapping, Sequence, Tuple

import numpy as np

from furuta_rt import params
from furuta_rt.controllers import analysis
from furuta_rt.engine import checks
from furuta_rt.study import bound
from furuta_rt.study.report.paper import CONTROLLERS, Cfgs

# ---------------------------------------------------------------------------
# Analysis block and the text
# ---------------------------------------------------------------------------

PAPER_POLES = (-7.0, -5.0, complex(-5, 5), complex(-5, -5))
PAPER_K_PD = (1.62, 8.1, 0.89, 1.18)


BOUND_RADII = (0.05, 0.2, 0.5)
BOUND_EPS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)


def _bound_row(
    th: Sequence[float], beta: float, gains: Mapping[str, float], om: float, r: float
) -> Dict[str, Any]:
    """The ultimate bound at radius r for q_d1 = sin(ω t), δ = max(1, ω, ω²), best ε of BOUND_EPS.

    Best: the bound applies with the smallest b; else the largest λmin(Q0).
    """
    delta = max(1.0, om, om * om)
    results = [
        bound.ultimate_bound(th, beta, gains, r, eps=eps, delta=delta, n_samples=1500, seed=1)
        for eps in BOUND_EPS
    ]

    def score(ub: Dict[str, Any]) -> Tuple[int, float]:
        if ub["applies"]:
            return (1, -float(ub["b"]))
        return (0, float(ub["lambda_min_Q0"]))

    ub = max(results, key=score)
    keep = (
        "eps",
        "k0",
        "c0",
        "c1",
        "norm_P",
        "lambda_min_Q0",
        "mu",
        "b",
        "applies",
        "reasons",
        "method",
    )
    return {"omega_rad_s": om, "delta": delta, "r": r, **{k: ub[k] for k in keep}}


def analysis_block(cfgs: Cfgs) -> Dict[str, Any]:
    """Tuning checks of the three paper configurations, the PD placement and an ultimate-bound scan."""
    any_om = next(iter(cfgs))
    c = cfgs[any_om]
    th = params.theta(c["fl"])
    beta = float(c["fl"].model.beta)
    place: Dict[str, Dict[str, Any]] = {}
    for fr in ("none", "viscous", "full"):
        K = analysis.place_pid(PAPER_POLES, th, beta, fr)
        place[fr] = {
            "K_PD": [float(k) for k in K],
            "K_PD_rounded": [float(f"{k:.3g}") for k in K],
            "max_abs_diff_to_paper": float(np.max(np.abs(K - np.array(PAPER_K_PD)))),
            "friction_terms": analysis.LIN_FRICTION_TERMS[fr],
        }
    closest = min(place, key=lambda fr: float(place[fr]["max_abs_diff_to_paper"]))
    viscous_k = np.array(place["viscous"]["K_PD"])
    only_kp2 = viscous_k.copy()
    only_kp2[1] = PAPER_K_PD[1]
    fl = c["fl"].controller.fl
    gains = {"kp": fl.kp, "delta1": fl.delta1, "delta2": fl.delta2}
    scan = [_bound_row(th, beta, gains, om, r) for om in cfgs for r in BOUND_RADII]
    return {
        "tuning_checks": {k: checks.tuning_checks(c[k]) for k in CONTROLLERS},
        "pid_placement": {
            "poles": [[p.real, p.imag] for p in map(complex, PAPER_POLES)],
            "paper_K_PD": list(PAPER_K_PD),
            "by_friction": place,
            "closest": closest,
            "paper_gains_poles_viscous": analysis.eig_pairs(
                analysis.closed_loop_eigenvalues(th, PAPER_K_PD, beta, "viscous")
            ),
            "viscous_with_paper_kp2_poles": analysis.eig_pairs(
                analysis.closed_loop_eigenvalues(th, only_kp2, beta, "viscous")
            ),
        },
        "bound_feasibility": [
            {
                "omega_rad_s": om,
                **bound.bound_feasibility(
                    th,
                    gains["delta1"],
                    gains["delta2"],
                    om * om * c["fl"].reference.amplitude_rad,
                    beta,
                ),
            }
            for om in cfgs
        ],
        "ultimate_bound_scan": {
            "Q": "identity",
            "eps_grid": list(BOUND_EPS),
            "method": scan[0]["method"] if scan else "",
            "rows": scan,
        },
    }
