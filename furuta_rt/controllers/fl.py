"""tau_fl, the feedback-linearisation tracking controller of eqs. (9)-(11):
its keys, how they fill the C struct, where it is singular, its tuning checks
(condition (48), the validity region (14)) and its cross-field findings.
The law itself: csrc/ctrl_fl.c."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, List, Mapping, Optional, Sequence

from furuta_rt.controllers import analysis
from furuta_rt.controllers.base import ControllerKind, Issue, Key, Model
from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config, ControllerFl


def fill(ctrl: Any, s: ControllerFl, model: Model) -> None:
    ctrl.fl.kp, ctrl.fl.delta1, ctrl.fl.delta2 = s.kp, s.delta1, s.delta2


def checks(cfg: Config, th: Sequence[float]) -> Dict[str, Any]:
    """tau_fl: ``kappa1``, ``kappa2``, ``A_eigenvalues`` ([re, im] pairs), ``hurwitz``
    (paper's (64), viscous), ``region_q2_rad`` (eq. 14), ``q2_limit_ok``
    (safety.q2_limit_rad < region), ``friction_terms`` and the same under
    ``coulomb_linearized``."""
    beta, q2_lim = float(cfg.model.beta), float(cfg.safety.q2_limit_rad)
    fl = cfg.controller.fl
    d1, d2 = float(fl.delta1), float(fl.delta2)
    out: Dict[str, Any] = {}
    visc = analysis.internal_dynamics(th, d1, d2, "viscous", beta)
    coul = analysis.internal_dynamics(th, d1, d2, "coulomb_linearized", beta)
    region = analysis.fl_region_q2(th)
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
                f"{head}: A is NOT Hurwitz for any Δ2: Δ1 = {d1:g} >= "
                f"θ5/{'θ7_eff' if name.startswith('Coulomb') else 'θ7'} = "
                f"{res['delta1_max']:.4g} makes the s¹ Routh coefficient negative "
                f"(max Re eig = {res['max_real_eig']:.4f})" + _coulomb_note(name, res)
            )
        else:
            v.append(
                f"{head}: A is NOT Hurwitz (max Re eig = {res['max_real_eig']:.4f}); "
                "raise Δ2 above κ2" + _coulomb_note(name, res)
            )
    v.append(
        f"validity region (14): |q2| < arccos(θ4/θ3) = {region:.4f} rad; safety q2 limit "
        f"{q2_lim:g} rad is {'inside' if q2_lim < region else 'NOT inside'} it"
    )
    out["verdicts"] = v
    return out


def _coulomb_note(name: str, res: Mapping[str, Any]) -> str:
    """Why a failed Coulomb-linearised check does not fail the config."""
    if not name.startswith("Coulomb"):
        return ""
    t7 = res.get("theta7_eff")
    eff = f" θ7_eff = {t7:.4g}" if isinstance(t7, (int, float)) else ""
    return (
        ". Informative only, not an error: the paper's condition (48) is the "
        "viscous one above; Coulomb friction linearised at zero speed (θ8 β, θ9 β) "
        f"counts as viscous damping{eff}, far more than the friction does once "
        "the joint moves, and with it the linear A is unstable at these gains; "
        "the config is judged on the viscous check"
    )


def tuning_margin(s: ControllerFl, th: Sequence[float]) -> Optional[float]:
    """delta2 - kappa2 of eq. (66) (> 0: condition (48) holds), None where kappa2
    is undefined."""
    k2 = analysis.kappa2(th, s.delta1)
    return None if k2 is None else float(s.delta2 - k2)


def findings(cfg: Config, th: Sequence[float]) -> List[Issue]:
    """Delta2 > kappa2 (the tuning condition (48)): an error unless
    allow_untuned makes it a warning."""
    if th[3] >= th[2]:  # g_z singular: the model's own error says so
        return []
    fl = cfg.controller.fl
    k2 = analysis.kappa2(th, fl.delta1)
    if k2 is None or fl.delta2 > k2:
        return []
    level = "warning" if fl.allow_untuned else "error"
    return [
        (
            level,
            "controller.fl.delta2",
            fl.delta2,
            f"> kappa2 = {k2:.4f} of eq. (66) for delta1 = {fl.delta1:g}: the tuning "
            "condition (48) that makes A of eq. (64) Hurwitz"
            + (
                "" if fl.allow_untuned else " (set controller.fl.allow_untuned: true to run anyway)"
            ),
        )
    ]


def note(s: ControllerFl, th: Sequence[float]) -> Optional[str]:
    """One line on the tuning condition, for a tuned result."""
    k2 = analysis.kappa2(th, s.delta1)
    return None if k2 is None else f"tuning condition: delta2 = {s.delta2:g} > kappa2 = {k2:.4f}"


KIND = ControllerKind(
    name="fl",
    c_kind=lib.FR_CTRL_FL,
    label="tau_fl (eq. 11)",
    symbol="τ_fl",
    keys={
        "kp": Key("float", 2.0, "K_p of eq. (11), 1/s", {"gt": 0, "le": 1000}),
        "delta1": Key("float", 6.0, "Δ1 of eq. (9), 1/s", {"gt": 0, "le": 1000}),
        "delta2": Key("float", 8.0, "Δ2 of eq. (9), 1/s", {"gt": 0, "le": 1000}),
        "allow_untuned": Key("bool", False, "accept Δ2 <= κ2 of eq. (66) (A not Hurwitz)"),
    },
    fill=fill,
    singular=lambda th, s: analysis.fl_region_q2(th),
    singular_what="arccos(theta4/theta3), where tau_fl is singular (eq. 14)",
    checks=checks,
    findings=findings,
    tuning_margin=tuning_margin,
    strict={"allow_untuned": False},
    note=note,
)
