"""tau_ot, the output-tracking controller of eq. (56): its keys, how they fill
the C struct, where it is singular and its tuning checks.  The law itself:
csrc/ctrl_ot.c."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, Sequence

from furuta_rt.controllers import analysis
from furuta_rt.controllers.base import ControllerKind, Key, Model
from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config, ControllerOt

OT_VARIANT = {"printed": lib.FR_OT_PRINTED, "exact": lib.FR_OT_EXACT}


def fill(ctrl: Any, s: ControllerOt, model: Model) -> None:
    ctrl.ot.r_star, ctrl.ot.h = s.r_star, s.h
    ctrl.ot.k1, ctrl.ot.k2, ctrl.ot.k3 = s.k1, s.k2, s.k3
    ctrl.ot.variant = OT_VARIANT[s.variant]


def checks(cfg: Config, th: Sequence[float]) -> Dict[str, Any]:
    """tau_ot: ``singular_q2_rad`` (None if never), ``q2_limit_ok``."""
    q2_lim = float(cfg.safety.q2_limit_rad)
    ot = cfg.controller.ot
    sing = analysis.ot_singular_q2(th, float(ot.r_star), float(ot.h), ot.variant)
    other = "exact" if ot.variant == "printed" else "printed"
    sing_other = analysis.ot_singular_q2(th, float(ot.r_star), float(ot.h), other)
    ok = sing is None or q2_lim < sing
    v = [
        f"tau_ot ({ot.variant}): G(q2) of (56) is singular at |q2| = "
        + (f"{sing:.4f} rad" if sing is not None else "never")
        + f"; safety q2 limit {q2_lim:g} rad is {'below' if ok else 'NOT below'} it"
    ]
    return {
        "variant": ot.variant,
        "singular_q2_rad": sing,
        f"singular_q2_rad_{other}": sing_other,
        "q2_limit_rad": q2_lim,
        "q2_limit_ok": bool(ok),
        "verdicts": v,
    }


KIND = ControllerKind(
    name="ot",
    c_kind=lib.FR_CTRL_OT,
    label="tau_ot (eq. 56)",
    symbol="τ_ot",
    keys={
        "r_star": Key("float", 0.55, "r* of eq. (55)", {"gt": 0, "le": 100}),
        "h": Key("float", 0.6, "h of eq. (55)", {"gt": 0, "le": 100}),
        "k1": Key("float", 6.0, "K1 of eq. (56), 1/s", {"gt": 0, "le": 1000}),
        "k2": Key("float", 8.0, "K2 of eq. (56), 1/s²", {"gt": 0, "le": 1000}),
        "k3": Key("float", 1.0, "K3 of eq. (56)", {"ge": 0, "le": 1000}),
        "variant": Key(
            "str",
            "printed",
            "theta2 (printed) or theta4 (exact) in G(q2)",
            {"choices": tuple(OT_VARIANT)},
        ),
    },
    fill=fill,
    singular=lambda th, s: analysis.ot_singular_q2(th, s.r_star, s.h, s.variant),
    singular_what="the |q2| where the denominator of G(q2) in tau_ot vanishes",
    checks=checks,
)
