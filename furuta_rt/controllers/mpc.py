"""The ``mpc`` controller kind: the constrained linear MPC's QP, condensed at
configuration time (in :func:`fill`, and again at every runtime `set`), solved
in the tick by csrc/ctrl_mpc.c.

In the error coordinates e = x - x_ref and v = u - u_ff (both held over the
horizon, the reference's own motion left to the next tick), the prediction
e_{k+1} = Ad e_k + Bd v_k and the cost

    sum_{k=0}^{N-1} (e_k' Q e_k + v_k' R v_k) + e_N' P e_N,

P the Riccati solution of the same Q and R (so that without active bounds
the first move is the LQR's), condense into the box-constrained QP

    min_v  1/2 v' H v + v' F e_0,   -tau_max - u_ff <= v_k <= tau_max - u_ff,

with e = Phi e_0 + Gamma v, H = Gamma' Qbar Gamma + Rbar, F = Gamma' Qbar
Phi (a common factor 2 dropped).  The C core (csrc/ctrl_mpc.c) solves it
every tick by Nesterov's accelerated projected gradient with the constant
momentum of a strongly convex objective, (sqrt(L) - sqrt(mu)) / (sqrt(L) +
sqrt(mu)), step 1/L, L and mu the extreme eigenvalues of H, all of them
computed here.

Why this solver: the only constraints are bounds on the inputs, so the
projection is a clamp and each iteration is one N x N matrix-vector product
(400 multiply-adds at N = 20) with nothing to factor in the tick; the
Hessian is constant, so the step and the momentum are fixed at
configuration, the iteration count bounds the tick's worst case
deterministically, and the warm start (last tick's sequence shifted) leaves
few iterations to do.  An ADMM solver (OSQP) handles general constraints
but needs a KKT factorisation and a generated-code toolchain for what a
clamp does here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Dict, List, Sequence

import numpy as np

from furuta_rt.controllers import linearize as lin
from furuta_rt.controllers import lqr
from furuta_rt.controllers.base import ControllerKind, Issue, Key, Model, never
from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config, ControllerMpc

Array = np.ndarray
MAX_N = int(lib.FR_MPC_MAX_N)


@dataclass(frozen=True)
class Condensed:
    H: Array  # N x N
    F: Array  # N x 4
    L: float  # largest eigenvalue of H
    mu: float  # smallest
    design: lqr.Design
    horizon: int
    block: int = 1

    @property
    def step(self) -> float:
        return 1.0 / self.L

    @property
    def momentum(self) -> float:
        a, b = np.sqrt(self.L), np.sqrt(self.mu)
        return float((a - b) / (a + b))


def condense(d: lqr.Design, N: int, block: int = 1) -> Condensed:
    """The QP of N moves, each held ``block`` periods in the prediction.
    With block > 1 the prediction steps by block periods (the ZOH at
    block T), the stage weights are block Q and block R (the cost of the
    block's periods) and the terminal cost is that coarse step's Riccati
    solution; with block = 1 it is the LQR's own P, so that without active
    bounds the first move is the LQR law's."""
    Q, R = d.Q * block, d.R * block
    if block == 1:
        Ad, Bd, P = d.lin.Ad, d.lin.Bd, d.P
    else:
        Ad, Bd = lin.zoh(d.lin.A, d.lin.B, d.lin.period_s * block)
        P = lqr.dare(Ad, Bd, Q, R)
    n = Ad.shape[0]
    Phi = np.zeros((N * n, n))  # rows k = 1..N
    Gam = np.zeros((N * n, N))
    Ak = np.eye(n)
    for k in range(N):
        Ak = Ad @ Ak
        Phi[k * n : (k + 1) * n] = Ak
    for k in range(N):  # e_{k+1} = sum_{j<=k} Ad^{k-j} Bd v_j
        for j in range(k + 1):
            Gam[k * n : (k + 1) * n, j] = (np.linalg.matrix_power(Ad, k - j) @ Bd)[:, 0]
    Qbar = np.zeros((N * n, N * n))
    for k in range(N):
        Qbar[k * n : (k + 1) * n, k * n : (k + 1) * n] = P if k == N - 1 else Q
    H = Gam.T @ Qbar @ Gam + float(R[0, 0]) * np.eye(N)
    H = 0.5 * (H + H.T)
    F = Gam.T @ Qbar @ Phi
    ev = np.linalg.eigvalsh(H)
    return Condensed(H, F, float(ev[-1]), float(ev[0]), d, N, block)


def condensed_of(s: ControllerMpc, model: Model) -> Condensed:
    """The QP of a validated controller.mpc section on the model."""
    d = lqr.design_of(s, model, "controller.mpc")
    return condense(d, int(s.horizon), int(s.block))


def fill_params(m: Any, c: Condensed, s: ControllerMpc) -> None:
    """Write the condensed QP into fr_mpc_params."""
    N = c.horizon
    m.horizon = N
    m.max_iter = int(s.max_iter)
    m.block = c.block
    m.tol = float(s.tol_nm)
    m.tau_max_nm = float(s.tau_max_nm)
    m.step = c.step
    m.momentum = c.momentum
    m.H[0 : N * N] = [float(v) for v in c.H.reshape(-1)]
    m.F[0 : N * 4] = [float(v) for v in c.F.reshape(-1)]
    lqr.fill_gains(m.lqr, c.design)


# ---- the kind ------------------------------------------------------------------

KEYS: Dict[str, Key] = {
    **lqr.KEYS,
    "horizon": Key("int", 20, "the horizon N, periods", {"ge": 1, "le": MAX_N}),
    "block": Key(
        "int",
        1,
        "periods each move is held in the prediction (the horizon is horizon × block "
        "periods); 1: the LQR's terminal cost, the unbounded first move is the LQR law's",
        {"ge": 1, "le": 1000},
    ),
    "tau_max_nm": Key(
        "float",
        2.0,
        "the hard torque bound of every move, N·m (<= safety.tau_max_nm)",
        {"gt": 0, "le": 1000},
    ),
    "max_iter": Key(
        "int",
        200,
        "the iteration budget per tick; a solve that needs more falls back to the LQR law",
        {"ge": 1, "le": 100000},
    ),
    "tol_nm": Key(
        "float",
        1e-6,
        "converged when no move changes by more than this in an iteration, N·m",
        {"gt": 0, "le": 1},
    ),
}


def fill(ctrl: Any, s: ControllerMpc, model: Model) -> None:
    """The condensed QP, only when mpc is the configured kind (as lqr.fill)."""
    if ctrl.kind != lib.FR_CTRL_MPC:
        return
    fill_params(ctrl.mpc, condensed_of(s, model), s)


def checks(cfg: Config, th: Sequence[float]) -> Dict[str, Any]:
    out = lqr.design_checks(cfg, th, "mpc")
    if "K" not in out:
        return out
    c = condensed_of(cfg.controller.mpc, lqr.model_of(cfg, th))
    out.update({"hessian_L": c.L, "hessian_mu": c.mu, "momentum": c.momentum})
    out["verdicts"].append(
        f"mpc: condensed Hessian condition {c.L / c.mu:.4g}, momentum {c.momentum:.4f}"
    )
    return out


def findings(cfg: Config, th: Sequence[float]) -> List[Issue]:
    """The design's errors (lqr's) and a bound the output clamp would cut."""
    out = lqr.design_findings(cfg, th, "mpc")
    m = cfg.controller.mpc
    lim = float(cfg.safety.tau_max_nm)
    if m.tau_max_nm > lim:
        out.append(
            (
                "error",
                "controller.mpc.tau_max_nm",
                m.tau_max_nm,
                f"<= safety.tau_max_nm = {lim:g}: the MPC's bound must be one the output "
                "clamp does not cut",
            )
        )
    return out


KIND = ControllerKind(
    name="mpc",
    c_kind=lib.FR_CTRL_MPC,
    label="constrained linear MPC (controllers/mpc.py)",
    symbol="MPC",
    keys=KEYS,
    fill=fill,
    singular=never,
    singular_what="",
    checks=checks,
    findings=findings,
)
