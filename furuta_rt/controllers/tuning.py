"""The tuning checks of each controller: what `furuta-rt check` and the report
say about a configuration (the tuning condition (48) of tau_fl, the validity
regions, the closed-loop poles of tau_pid), JSON-serialisable, with verdict
lines.  Each takes the config and theta1..theta9 (read by
:func:`furuta_rt.params.theta`); the registry (:mod:`furuta_rt.controllers`)
says which check belongs to which controller kind.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Sequence

import numpy as np

from furuta_rt.controllers.analysis import (
    LIN_FRICTION_TERMS,
    closed_loop_eigenvalues,
    eig_pairs,
    fl_region_q2,
    internal_dynamics,
    linearize_error_dynamics,
    ot_singular_q2,
)


def fl_checks(cfg: Mapping[str, Any], th: Sequence[float]) -> Dict[str, Any]:
    """tau_fl: ``kappa1``, ``kappa2``, ``A_eigenvalues`` ([re, im] pairs), ``hurwitz``
    (paper's (64), viscous), ``region_q2_rad`` (eq. 14), ``q2_limit_ok``
    (safety.q2_limit_rad < region), ``friction_terms`` and the same under
    ``coulomb_linearized``."""
    beta, q2_lim = float(cfg["model"]["beta"]), float(cfg["safety"]["q2_limit_rad"])
    fl = cfg["controller"]["fl"]
    d1, d2 = float(fl["delta1"]), float(fl["delta2"])
    out: Dict[str, Any] = {}
    visc = internal_dynamics(th, d1, d2, "viscous", beta)
    coul = internal_dynamics(th, d1, d2, "coulomb_linearized", beta)
    region = fl_region_q2(th)
    out.update(
        {
            "kappa1": visc["kappa1"],
            "kappa2": visc["kappa2"],
            "A_eigenvalues": visc["eigenvalues"],
            "hurwitz": visc["hurwitz"],
            "delta1_max": visc["delta1_max"],
            "friction_terms": visc["friction_terms"],
            "A": visc["A"],
            "region_q2_rad": region,
            "q2_limit_rad": q2_lim,
            "q2_limit_ok": bool(q2_lim < region),
            "coulomb_linearized": {
                k: coul[k]
                for k in (
                    "kappa1",
                    "kappa2",
                    "hurwitz",
                    "delta1_max",
                    "theta7_eff",
                    "friction_terms",
                    "A",
                )
            }
            | {"A_eigenvalues": coul["eigenvalues"]},
        }
    )
    v: List[str] = []
    for name, res in (("viscous (paper's (64))", visc), ("Coulomb linearised", coul)):
        k2 = res["kappa2"]
        k2s = "undefined" if k2 is None else f"{k2:.4f}"
        cmp = ">" if k2 is not None and d2 > k2 else "<="
        head = f"{name}: Δ2 = {d2:g} {cmp} κ2 = {k2s} (κ1 = {res['kappa1']:.4f})"
        if res["hurwitz"]:
            v.append(
                f"{head}: A is Hurwitz (tuning condition (48) holds), "
                f"max Re eig = {res['max_real_eig']:.4f}"
            )
        elif not res["kappa_conditions_sufficient"]:
            v.append(
                f"{head}: A is NOT Hurwitz for any Δ2: Δ1 = {d1:g} >= θ5/θ7 = "
                f"{res['delta1_max']:.4g} makes the s¹ Routh coefficient negative "
                f"(max Re eig = {res['max_real_eig']:.4f})"
            )
        else:
            v.append(
                f"{head}: A is NOT Hurwitz (max Re eig = {res['max_real_eig']:.4f}); "
                "raise Δ2 above κ2"
            )
    v.append(
        f"validity region (14): |q2| < arccos(θ4/θ3) = {region:.4f} rad; safety q2 limit "
        f"{q2_lim:g} rad is {'inside' if q2_lim < region else 'NOT inside'} it"
    )
    out["verdicts"] = v
    return out


def ot_checks(cfg: Mapping[str, Any], th: Sequence[float]) -> Dict[str, Any]:
    """tau_ot: ``singular_q2_rad`` (None if never), ``q2_limit_ok``."""
    q2_lim = float(cfg["safety"]["q2_limit_rad"])
    ot = cfg["controller"]["ot"]
    sing = ot_singular_q2(th, float(ot["r_star"]), float(ot["h"]), ot["variant"])
    other = "exact" if ot["variant"] == "printed" else "printed"
    sing_other = ot_singular_q2(th, float(ot["r_star"]), float(ot["h"]), other)
    ok = sing is None or q2_lim < sing
    v = [
        f"tau_ot ({ot['variant']}): G(q2) of (56) is singular at |q2| = "
        + (f"{sing:.4f} rad" if sing is not None else "never")
        + f"; safety q2 limit {q2_lim:g} rad is {'below' if ok else 'NOT below'} it"
    ]
    return {
        "variant": ot["variant"],
        "singular_q2_rad": sing,
        f"singular_q2_rad_{other}": sing_other,
        "q2_limit_rad": q2_lim,
        "q2_limit_ok": bool(ok),
        "verdicts": v,
    }


def pid_checks(cfg: Mapping[str, Any], th: Sequence[float]) -> Dict[str, Any]:
    """tau_pid: ``closed_loop[friction]`` eigenvalues of A_lin - B K_PD and
    ``hurwitz`` for friction none, viscous, full."""
    beta = float(cfg["model"]["beta"])
    k_pd = [float(k) for k in cfg["controller"]["pid"]["k_pd"]]
    out: Dict[str, Any] = {"k_pd": k_pd, "closed_loop": {}, "verdicts": []}
    for fr in ("none", "viscous", "full"):
        eig = closed_loop_eigenvalues(th, k_pd, beta, fr)
        hur = bool(np.max(eig.real) < 0)
        out["closed_loop"][fr] = {
            "eigenvalues": eig_pairs(eig),
            "hurwitz": hur,
            "friction_terms": LIN_FRICTION_TERMS[fr],
        }
        poles = ", ".join(f"{complex(a, b):.3f}".strip("()") for a, b in eig_pairs(eig))
        out["verdicts"].append(
            f"PD part, linearisation with friction '{fr}': poles of "
            f"A_lin - B K_PD (51) = {poles}: {'Hurwitz' if hur else 'NOT Hurwitz'}"
        )
    return out


def none_checks(cfg: Mapping[str, Any], th: Sequence[float]) -> Dict[str, Any]:
    """No controller: the open loop's eigenvalues (viscous friction)."""
    A, _ = linearize_error_dynamics(th, float(cfg["model"]["beta"]), "viscous")
    eig = np.linalg.eigvals(A)
    return {
        "open_loop_eigenvalues": eig_pairs(eig),
        "verdicts": [
            f"no controller: the open loop (viscous) has max Re eig = "
            f"{float(np.max(eig.real)):.4f} (the upright pendulum is unstable)"
        ],
    }


def armpd_checks(cfg: Mapping[str, Any], th: Sequence[float]) -> Dict[str, Any]:
    """The arm PD of identification: the pendulum hangs, so there is no upright
    region to check; says so."""
    a = cfg["controller"]["armpd"]
    return {
        "kp_nm_per_rad": a["kp_nm_per_rad"],
        "kd_nm_s_per_rad": a["kd_nm_s_per_rad"],
        "verdicts": [
            "arm PD (identification): the pendulum hangs; the q2 limit does not "
            "apply and no upright tuning condition does"
        ],
    }
