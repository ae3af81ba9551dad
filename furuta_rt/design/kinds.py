"""What the controller registry (furuta_rt/controllers.py) needs of the
``lqr`` and ``mpc`` kinds: their config keys as plain data, how a whole
config fills their C structs (the design runs here, at configuration and at
every runtime `set`, never in the tick), their `check` output and the
config errors they add (:func:`findings`)."""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Tuple

import numpy as np

from furuta_rt.design import linearize as lin
from furuta_rt.design import lqr, mpc

Config = Mapping[str, Any]
#: (kind, default, doc, bounds) of each key, as controllers.Key takes them
KeySpec = Tuple[str, Any, str, Dict[str, Any]]

_COMMON: Dict[str, KeySpec] = {
    "q": (
        "floats",
        [20.0, 60.0, 1.0, 1.0],
        "the state weight Q: 4 diagonal values or 16 (a 4x4, row-major) in the order "
        "(q1, q2, dq1, dq2), 1/rad² and s²/rad²; symmetric positive semi-definite",
        {"ge": -1e9, "le": 1e9},
    ),
    "r": ("float", 1.0, "the torque weight R, 1/(N·m)²", {"gt": 0, "le": 1e9}),
    "friction": (
        "str",
        "viscous",
        "the friction terms of the linearisation designed on",
        {"choices": tuple(lin.FRICTION)},
    ),
    "feedforward": (
        "str",
        "sine",
        "the reference's feedforward: sine (the linear plant's exact motion along the sine "
        "reference), arm (the arm's inverse dynamics, pendulum upright) or none",
        {"choices": tuple(lqr.FEEDFORWARD)},
    ),
}

LQR_KEYS: Dict[str, KeySpec] = dict(_COMMON)
MPC_KEYS: Dict[str, KeySpec] = {
    **_COMMON,
    "horizon": ("int", 20, "the horizon N, periods", {"ge": 1, "le": mpc.MAX_N}),
    "block": (
        "int",
        1,
        "periods each move is held in the prediction (the horizon is horizon × block "
        "periods); 1: the LQR's terminal cost, the unbounded first move is the LQR law's",
        {"ge": 1, "le": 1000},
    ),
    "tau_max_nm": (
        "float",
        2.0,
        "the hard torque bound of every move, N·m (<= safety.tau_max_nm)",
        {"gt": 0, "le": 1000},
    ),
    "max_iter": (
        "int",
        200,
        "the iteration budget per tick; a solve that needs more falls back to the LQR law",
        {"ge": 1, "le": 100000},
    ),
    "tol_nm": (
        "float",
        1e-6,
        "converged when no move changes by more than this in an iteration, N·m",
        {"gt": 0, "le": 1},
    ),
}


def fill_lqr(ctrl: Any, cfg: Config) -> None:
    if cfg["controller"]["kind"] != "lqr":
        return
    lqr.fill_gains(ctrl.lqr, lqr.from_section(cfg, "lqr"))


def fill_mpc(ctrl: Any, cfg: Config) -> None:
    if cfg["controller"]["kind"] != "mpc":
        return
    mpc.fill(ctrl.mpc, mpc.from_config(cfg), cfg["controller"]["mpc"])


def _checks(cfg: Config, name: str) -> Dict[str, Any]:
    try:
        d = lqr.from_section(cfg, name)
    except ValueError as e:
        return {"verdicts": [f"not designed: {e}"]}
    out: Dict[str, Any] = {
        "K": d.K.reshape(-1).tolist(),
        "poles": [[float(z.real), float(z.imag)] for z in d.poles],
        "max_abs_pole": float(np.abs(d.poles).max()),
        "verdicts": [
            f"{name}: K = [{', '.join(f'{k:.5g}' for k in d.K.reshape(-1))}]; discrete poles "
            f"|z| <= {float(np.abs(d.poles).max()):.6f} (stable)",
        ],
    }
    if name == "mpc":
        m = cfg["controller"]["mpc"]
        c = mpc.condense(d, int(m["horizon"]), int(m["block"]))
        out.update({"hessian_L": c.L, "hessian_mu": c.mu, "momentum": c.momentum})
        out["verdicts"].append(
            f"mpc: condensed Hessian condition {c.L / c.mu:.4g}, momentum {c.momentum:.4f}"
        )
    return out


def lqr_checks(cfg: Config, th: Any) -> Dict[str, Any]:
    return _checks(cfg, "lqr")


def mpc_checks(cfg: Config, th: Any) -> Dict[str, Any]:
    return _checks(cfg, "mpc")


def findings(cfg: Config) -> List[Tuple[str, Any, str]]:
    """(path, value, allowed) of every error of the configured lqr or mpc
    kind: Q/R, the model's stabilisability, the MPC's bound."""
    kind = cfg["controller"]["kind"]
    if kind not in ("lqr", "mpc"):
        return []
    out: List[Tuple[str, Any, str]] = []
    try:
        lqr.from_section(cfg, kind)
    except lqr.DesignError as e:
        out.append((e.path, e.value, e.allowed))
    except ValueError as e:  # the Riccati equation or the linearisation
        out.append((f"controller.{kind}.q", cfg["controller"][kind]["q"], str(e)))
    if kind == "mpc":
        m = cfg["controller"]["mpc"]
        lim = float(cfg["safety"]["tau_max_nm"])
        if m["tau_max_nm"] > lim:
            out.append(
                (
                    "controller.mpc.tau_max_nm",
                    m["tau_max_nm"],
                    f"<= safety.tau_max_nm = {lim:g}: the MPC's bound must be one the output "
                    "clamp does not cut",
                )
            )
    return out
