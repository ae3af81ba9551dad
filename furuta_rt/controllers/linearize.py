"""The linearisation of eqs. (1)-(4) at an equilibrium, continuous and
zero-order-hold discrete.

State order (q1, q2, dq1, dq2) in rad and rad/s, input tau (N*m).  The
matrices are analytic (the Jacobian of eq. 2 at dq = 0, where C dq is
quadratic and the derivative of M^-1 multiplies a zero vector):

    A = [[0, I], [M0^-1 Kg, -M0^-1 D]],   B = [0, 0, (M0^-1)[:, 0]]^T

with M0 = M(q2*), Kg = diag(0, theta5 cos q2*) and D the linearised damping
of ``friction`` (``none``: 0; ``viscous``: diag(theta6, theta7); ``full``:
the Coulomb terms linearised too, theta6 + theta8 beta, theta7 + theta9
beta, valid only for |dq| << 1/beta).  :func:`jacobian_fd` takes the same
Jacobian by central differences of the C model (fr_model_accel), which is
what :func:`linearize` checks the analytic one against before it returns.

The discretisation is the exact ZOH one, expm([[A, B], [0, 0]] T) by
scaling and squaring with a Pade(13) approximant (Higham 2005), the method
scipy.linalg.expm uses; numpy alone, so the runtime needs no scipy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, List, Sequence, Tuple

import numpy as np

from furuta_rt.core import ffi, lib

Array = np.ndarray

#: the equilibria a linearisation can be taken at: q2* (rad)
OPERATING_POINTS = {"upright": 0.0, "hanging": math.pi}
FRICTION = {
    "none": "no friction: theta6..theta9 left out",
    "viscous": "viscous theta6 dq1, theta7 dq2; the Coulomb terms are left out",
    "full": "viscous plus the Coulomb terms linearised at dq = 0 (theta8 beta, theta9 beta); "
    "valid only for |dq| << 1/beta",
}
STATE = ("q1", "q2", "dq1", "dq2")
STATE_UNITS = ("rad", "rad", "rad/s", "rad/s")
#: how close the C model's finite-difference Jacobian must be to the analytic one
FD_TOL = 1e-6


@dataclass(frozen=True)
class Linearization:
    A: Array  # 4x4, 1/s and 1/s^2
    B: Array  # 4x1, per N*m
    Ad: Array  # 4x4, ZOH at period_s
    Bd: Array  # 4x1
    x0: Array  # the operating point (q1, q2, dq1, dq2)
    period_s: float
    theta: Tuple[float, ...]
    beta: float
    at: str
    friction: str
    fd_max_abs_diff: float  # |analytic - finite difference of the C model|, max

    def as_dict(self) -> Dict[str, Any]:
        """The JSON form (the keys scripts rely on: A, B, Ad, Bd, x0, period_s, theta)."""
        return {
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "Ad": self.Ad.tolist(),
            "Bd": self.Bd.tolist(),
            "x0": self.x0.tolist(),
            "period_s": self.period_s,
            "theta": list(self.theta),
            "beta": self.beta,
            "at": self.at,
            "friction": self.friction,
            "friction_terms": FRICTION[self.friction],
            "state": list(STATE),
            "units": {
                "state": list(STATE_UNITS),
                "input": "tau, N*m",
                "A": "d(dx/dt)/dx, 1/s or 1/s^2",
                "B": "d(dx/dt)/dtau, per N*m",
                "theta": "theta1..theta9 of Table I (kg*m^2, N*m, N*m*s/rad, N*m)",
                "period_s": "s",
            },
            "fd_max_abs_diff": self.fd_max_abs_diff,
        }


def _damping(th: Sequence[float], beta: float, friction: str) -> Array:
    if friction == "none":
        return np.zeros((2, 2))
    if friction == "viscous":
        return np.diag([th[5], th[6]])
    if friction == "full":
        return np.diag([th[5] + th[7] * beta, th[6] + th[8] * beta])
    raise ValueError(f"friction must be one of {sorted(FRICTION)}, got {friction!r}")


def continuous(
    theta: Sequence[float], beta: float = 100.0, at: str = "upright", friction: str = "viscous"
) -> Tuple[Array, Array]:
    """(A, B) at the equilibrium ``at`` (analytic)."""
    th = [float(v) for v in theta]
    if len(th) != 9:
        raise ValueError(f"theta must hold theta1..theta9, got {len(th)} values")
    q2 = OPERATING_POINTS[at]
    c = math.cos(q2)
    M0 = np.array([[th[0] + th[1] * math.sin(q2) ** 2, th[2] * c], [th[2] * c, th[3]]])
    Mi = np.linalg.inv(M0)
    Kg = np.array([[0.0, 0.0], [0.0, th[4] * c]])
    D = _damping(th, beta, friction)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [Mi @ Kg, -Mi @ D]])
    B = np.concatenate([[0.0, 0.0], Mi[:, 0]]).reshape(4, 1)
    return A, B


def _c_params(theta: Sequence[float], beta: float, friction: str) -> Any:
    p = ffi.new("fr_params *")
    th = [float(v) for v in theta]
    if friction == "none":
        th[5:9] = [0.0] * 4
    elif friction == "viscous":
        th[7:9] = [0.0, 0.0]
    p.theta = th
    p.beta = beta
    return p


def jacobian_fd(
    theta: Sequence[float],
    beta: float = 100.0,
    at: str = "upright",
    friction: str = "viscous",
    h: float = 1e-6,
) -> Tuple[Array, Array]:
    """(A, B) by central differences of the C model's ddq (fr_model_accel)
    with the friction terms of ``friction`` (the others set to zero)."""
    p = _c_params(theta, beta, friction)
    x0 = np.array([0.0, OPERATING_POINTS[at], 0.0, 0.0])
    q = ffi.new("double[2]")
    dq = ffi.new("double[2]")
    ddq = ffi.new("double[2]")

    def f(x: Array, tau: float) -> Array:
        q[0], q[1], dq[0], dq[1] = (float(v) for v in x)
        lib.fr_model_accel(p, q, dq, tau, ddq)
        return np.array([x[2], x[3], ddq[0], ddq[1]])

    A = np.zeros((4, 4))
    for j in range(4):
        d = np.zeros(4)
        d[j] = h
        A[:, j] = (f(x0 + d, 0.0) - f(x0 - d, 0.0)) / (2 * h)
    B = ((f(x0, h) - f(x0, -h)) / (2 * h)).reshape(4, 1)
    return A, B


# ---- the matrix exponential (numpy only) -------------------------------------

_PADE13 = (
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
)


def expm(M: Array) -> Array:
    """exp(M): scaling and squaring with the Pade(13) approximant (Higham,
    SIAM J. Matrix Anal. Appl. 26(4), 2005), theta13 = 5.37."""
    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    norm = float(np.linalg.norm(M, 1))
    s = max(0, int(math.ceil(math.log2(norm / 5.371920351148152)))) if norm > 0 else 0
    X = M / (2.0**s)
    b = _PADE13
    I_ = np.eye(n)
    X2 = X @ X
    X4 = X2 @ X2
    X6 = X4 @ X2
    U = X @ (
        X6 @ (b[13] * X6 + b[11] * X4 + b[9] * X2) + b[7] * X6 + b[5] * X4 + b[3] * X2 + b[1] * I_
    )
    V = X6 @ (b[12] * X6 + b[10] * X4 + b[8] * X2) + b[6] * X6 + b[4] * X4 + b[2] * X2 + b[0] * I_
    E = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        E = E @ E
    return E


def zoh(A: Array, B: Array, T: float) -> Tuple[Array, Array]:
    """(Ad, Bd) of the zero-order hold at period T: expm([[A, B], [0, 0]] T)."""
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


def linearize(
    theta: Sequence[float],
    beta: float,
    period_s: float,
    at: str = "upright",
    friction: str = "viscous",
) -> Linearization:
    """The linearisation at ``at``; ValueError if the C model's Jacobian
    disagrees with the analytic one (a model changed without this module)."""
    if at not in OPERATING_POINTS:
        raise ValueError(f"at must be one of {sorted(OPERATING_POINTS)}, got {at!r}")
    A, B = continuous(theta, beta, at, friction)
    Afd, Bfd = jacobian_fd(theta, beta, at, friction)
    scale = max(1.0, float(np.abs(A).max()), float(np.abs(B).max()))
    diff = max(float(np.abs(A - Afd).max()), float(np.abs(B - Bfd).max()))
    if not diff <= FD_TOL * scale:
        raise ValueError(
            f"the analytic linearisation and the C model's disagree by {diff:.3g} "
            f"(allowed {FD_TOL * scale:.3g}): rebuild with `pip install -e .`"
        )
    Ad, Bd = zoh(A, B, period_s)
    x0 = np.array([0.0, OPERATING_POINTS[at], 0.0, 0.0])
    return Linearization(
        A,
        B,
        Ad,
        Bd,
        x0,
        float(period_s),
        tuple(float(t) for t in theta),
        float(beta),
        at,
        friction,
        diff,
    )


def controllability(A: Array, B: Array) -> Tuple[int, float]:
    """(rank, smallest singular value relative to the largest) of [B AB A^2B A^3B]."""
    n = A.shape[0]
    blocks: List[Array] = [B]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    sv = np.linalg.svd(np.hstack(blocks), compute_uv=False)
    rel = float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0
    return int(np.sum(sv > sv[0] * 1e-10)), rel
