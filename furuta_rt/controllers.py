"""The controller registry: one entry per `controller.kind`.

Each entry says everything the Python side knows about a control law: its C
constant (``FR_CTRL_*`` in ``csrc/furuta.h``), its config keys (the section
``controller.<kind>``, declared here as plain data and turned into schema
fields by :mod:`furuta_rt.config.schema`), how those keys fill the C struct,
which keys may change while the loop runs, the |q2| where it becomes singular,
its tuning checks and its labels.  Adding a control law touches its C file,
this registry and its tests.

This module imports no config code (the schema imports it), so the registry
can be read from anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Mapping, Optional, Sequence

from furuta_rt.core import lib
from furuta_rt.design import kinds as design_kinds
from furuta_rt.study import analysis, tuning

Config = Mapping[str, Any]


@dataclass(frozen=True)
class Key:
    """One key of a controller's config section: a schema field as data
    (``kind`` and ``bounds`` as :class:`furuta_rt.config.schema.Field` takes
    them)."""

    kind: str
    default: Any
    doc: str
    bounds: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ControllerKind:
    name: str  #: the value of controller.kind
    c_kind: int  #: FR_CTRL_* of csrc/furuta.h
    label: str  #: what the CLI prints, e.g. "tau_fl (eq. 11)"
    symbol: str  #: what tables and figures print, e.g. "τ_fl"
    keys: Mapping[str, Key]  #: the section controller.<name>
    #: writes the section into the C struct fr_ctrl_params (``ctrl.<name>``)
    fill: Callable[[Any, Mapping[str, Any]], None]
    #: the |q2| (rad) where the law is singular, or None: (theta1..9, section)
    singular: Callable[[Sequence[float], Mapping[str, Any]], Optional[float]]
    singular_what: str  #: the reason, for a config error
    #: the tuning checks of `check`: (config, theta1..9) -> JSON-able dict with verdicts
    checks: Callable[[Config, Sequence[float]], Dict[str, Any]]
    runtime_settable: bool = True  #: controller.<name>.* may change while running
    #: fills from the whole config instead of ``fill`` (a design from the model
    #: and the period: lqr, mpc); run at configuration and at every runtime set
    fill_config: Optional[Callable[[Any, Config], None]] = None

    @property
    def hanging(self) -> bool:
        """Runs with the pendulum hanging: the tick skips the upright q2 limit
        for it, and no upright catch applies (the C core's fr_ctrl_hanging)."""
        return bool(lib.fr_ctrl_hanging(self.c_kind))


def _fill_fl(ctrl: Any, s: Mapping[str, Any]) -> None:
    ctrl.fl.kp, ctrl.fl.delta1, ctrl.fl.delta2 = s["kp"], s["delta1"], s["delta2"]


def _fill_pid(ctrl: Any, s: Mapping[str, Any]) -> None:
    ctrl.pid.k_pd = s["k_pd"]
    ctrl.pid.k_i = s["k_i"]


OT_VARIANT = {"printed": lib.FR_OT_PRINTED, "exact": lib.FR_OT_EXACT}


def _fill_ot(ctrl: Any, s: Mapping[str, Any]) -> None:
    ctrl.ot.r_star, ctrl.ot.h = s["r_star"], s["h"]
    ctrl.ot.k1, ctrl.ot.k2, ctrl.ot.k3 = s["k1"], s["k2"], s["k3"]
    ctrl.ot.variant = OT_VARIANT[s["variant"]]


def _fill_none(ctrl: Any, s: Mapping[str, Any]) -> None:
    pass


def _never(theta: Sequence[float], s: Mapping[str, Any]) -> Optional[float]:
    return None


FL = ControllerKind(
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
    fill=_fill_fl,
    singular=lambda th, s: analysis.fl_region_q2(th),
    singular_what="arccos(theta4/theta3), where tau_fl is singular (eq. 14)",
    checks=tuning.fl_checks,
)

PID = ControllerKind(
    name="pid",
    c_kind=lib.FR_CTRL_PID,
    label="tau_pid (eq. 53)",
    symbol="τ_pid",
    keys={
        "k_pd": Key(
            "floats",
            [1.62, 8.1, 0.89, 1.18],
            "[k_p1, k_p2] N·m/rad, [k_d1, k_d2] N·m·s/rad of eq. (49)",
            {"length": 4, "ge": -1000, "le": 1000},
        ),
        "k_i": Key(
            "floats",
            [0.17, 1.75],
            "[k_i1, k_i2] N·m/(rad·s) of eq. (53)",
            {"length": 2, "ge": -1000, "le": 1000},
        ),
    },
    fill=_fill_pid,
    singular=_never,
    singular_what="",
    checks=tuning.pid_checks,
)

OT = ControllerKind(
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
    fill=_fill_ot,
    singular=lambda th, s: analysis.ot_singular_q2(th, s["r_star"], s["h"], s["variant"]),
    singular_what="the |q2| where the denominator of G(q2) in tau_ot vanishes",
    checks=tuning.ot_checks,
)


def _fill_armpd(ctrl: Any, s: Mapping[str, Any]) -> None:
    ctrl.armpd.kp, ctrl.armpd.kd = s["kp_nm_per_rad"], s["kd_nm_s_per_rad"]


ARMPD = ControllerKind(
    name="armpd",
    c_kind=lib.FR_CTRL_ARMPD,
    label="arm PD (identification, pendulum hanging)",
    symbol="PD_arm",
    keys={
        "kp_nm_per_rad": Key(
            "float", 1.2, "arm PD proportional gain, N·m/rad", {"ge": 0, "le": 100}
        ),
        "kd_nm_s_per_rad": Key(
            "float", 0.05, "arm PD derivative gain, N·m·s/rad", {"ge": 0, "le": 10}
        ),
    },
    fill=_fill_armpd,
    singular=_never,
    singular_what="",
    checks=tuning.armpd_checks,
)

NONE = ControllerKind(
    name="none",
    c_kind=lib.FR_CTRL_NONE,
    label="no control (zero torque)",
    symbol="none",
    keys={},
    fill=_fill_none,
    singular=_never,
    singular_what="",
    checks=tuning.none_checks,
)


def _keys(specs: Mapping[str, Any]) -> Dict[str, Key]:
    return {k: Key(kind, default, doc, bounds) for k, (kind, default, doc, bounds) in specs.items()}


LQR = ControllerKind(
    name="lqr",
    c_kind=lib.FR_CTRL_LQR,
    label="discrete LQR around upright (furuta_rt/design/lqr.py)",
    symbol="LQR",
    keys=_keys(design_kinds.LQR_KEYS),
    fill=_fill_none,
    singular=_never,
    singular_what="",
    checks=design_kinds.lqr_checks,
    fill_config=design_kinds.fill_lqr,
)

MPC = ControllerKind(
    name="mpc",
    c_kind=lib.FR_CTRL_MPC,
    label="constrained linear MPC (furuta_rt/design/mpc.py)",
    symbol="MPC",
    keys=_keys(design_kinds.MPC_KEYS),
    fill=_fill_none,
    singular=_never,
    singular_what="",
    checks=design_kinds.mpc_checks,
    fill_config=design_kinds.fill_mpc,
)

#: every controller kind, by its config name
REGISTRY: Dict[str, ControllerKind] = {k.name: k for k in (FL, PID, OT, ARMPD, NONE, LQR, MPC)}
#: the paper's three controllers, in the order of its tables
PAPER_KINDS = ("pid", "ot", "fl")


def get(name: str) -> ControllerKind:
    return REGISTRY[name]


def fill(ctrl: Any, cfg: Config) -> None:
    """Write controller.kind and every controller's section into fr_ctrl_params
    (all of them, so that a runtime change of kind finds its gains set)."""
    c = cfg["controller"]
    ctrl.kind = REGISTRY[c["kind"]].c_kind
    for k in REGISTRY.values():
        if k.fill_config is not None:
            k.fill_config(ctrl, cfg)
        elif k.keys:
            k.fill(ctrl, c[k.name])


def runtime_prefixes() -> tuple:
    """The controller keys that may change while the loop runs."""
    return tuple(
        f"controller.{k.name}." for k in REGISTRY.values() if k.keys and k.runtime_settable
    )
