"""An estimate of the ultimate bound of tau_fl's closed loop, eqs. (25)-(45)
of Aguilar-Avelar & Moreno-Valenzuela (2016), and whether its conditions can
hold for a reference.  numpy only; the internal dynamics it bounds are in
:mod:`furuta_rt.controllers.analysis`.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Union

import numpy as np

from furuta_rt.controllers.analysis import (
    FRICTION_TERMS,
    fl_region_q2,
    internal_matrix,
    theta7_effective,
    theta_array,
    w1,
    w2,
)

Theta = Union[Sequence[float], np.ndarray]  # theta1..theta9
Array = np.ndarray


def lyapunov(A: Array, Q: Array) -> Array:
    """P with (P A + A^T P) / 2 = -Q, eq. (31), by Kronecker products.

    Row-major vec: vec(P A) = (I kron A^T) vec P and vec(A^T P) = (A^T kron I) vec P.
    """
    A = np.asarray(A, dtype=float)
    Q = np.asarray(Q, dtype=float)
    n = A.shape[0]
    eye = np.eye(n)
    L = np.kron(eye, A.T) + np.kron(A.T, eye)
    P = np.linalg.solve(L, (-2.0 * Q).reshape(-1)).reshape(n, n)
    return 0.5 * (P + P.T)


def _ball(rng: np.random.Generator, n: int, dim: int, r: float) -> Array:
    """n points uniform in the closed ball of radius r in R^dim (origin included as the first)."""
    v = rng.standard_normal((n, dim))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    rad = r * rng.random(n) ** (1.0 / dim)
    pts = v * rad[:, None]
    pts[0] = 0.0
    return pts


def _box(rng: np.random.Generator, n: int, delta: float) -> Array:
    """n points of [-delta, delta]^2: half at random corners, half uniform."""
    pts = rng.uniform(-delta, delta, (n, 2))
    half = n // 2
    pts[:half] = delta * rng.choice([-1.0, 1.0], (half, 2))
    return pts


def _jac(f: Callable[[Array], Array], X: Array, h: float = 1e-6) -> Array:
    """Central-difference Jacobians of f: (n, d) -> (n, m) at each row of X: (n, m, d)."""
    cols = []
    for j in range(X.shape[1]):
        step = np.zeros(X.shape[1])
        step[j] = h
        cols.append((f(X + step) - f(X - step)) / (2.0 * h))
    return np.stack(cols, axis=-1)


def _spec(J: Array) -> Array:
    return np.linalg.norm(J, ord=2, axis=(-2, -1))


def ultimate_bound(
    theta: Theta,
    beta: float,
    gains: Mapping[str, float],
    r: float,
    Q: Optional[Any] = None,
    eps: float = 1.0,
    gamma: Optional[float] = None,
    delta: float = 1.0,
    n_samples: int = 4000,
    seed: int = 0,
    friction: str = "viscous",
) -> Dict[str, Any]:
    """An estimate of mu (42) and the ultimate bound b (45) of Proposition 1.

    ``gains``: ``kp``, ``delta1``, ``delta2`` of tau_fl.  ``delta`` bounds
    |dqd1|, |ddqd1| as in (7) (for q_d1 = sin(w t): max(1, w, w^2)).

    Method (an estimate, not a proof): k0 (26)-(27), c0 (28) and c1 (29) are
    maxima over B_r (25) and t, and are estimated by random sampling, so
    each is a lower bound on the true maximum and mu, b are lower bounds
    too.  ``n_samples`` points z = [eta, zeta1] uniform in B_r (origin
    included) and (dqd1, ddqd1) in [-delta, delta]^2 (half at the corners)
    give k0 = max ||d sigma / dz|| (sigma of (23)), c0 = max over eta in B_0
    (zeta1 = 0, the same points projected into ||eta|| <= r) of
    ||d Psi / d eta|| (Psi of (24)) and c1 = max ||w2(t, 0, eta)||; Jacobians
    by central differences, norms spectral.  w1, w2 are (61)-(62) (with the
    linearised pendulum Coulomb term in A and tanh in w1 for
    ``friction="coulomb_linearized"``).  P solves (31) for ``Q`` (default
    I), Q0 is (39), mu = eps c1 ||P|| / gamma (42) with 0 < gamma <
    lambda_min(Q0) (default lambda_min(Q0)/2), b = sqrt(lambda_max(Pv) /
    lambda_min(Pv)) mu (45).  ``applies`` is False, with the reasons, when A
    is not Hurwitz, P is not positive definite, lambda_min(Q0) <= 0,
    gamma >= lambda_min(Q0) or r <= b (the bound needs r > b).
    """
    th = theta_array(theta)
    region = fl_region_q2(th)
    if not 0.0 < r < region:
        raise ValueError(
            f"r must lie in (0, arccos(theta4/theta3) = {region:.4f}) rad so that "
            "H of (16) stays invertible on B_r"
        )
    kp, d1, d2 = float(gains["kp"]), float(gains["delta1"]), float(gains["delta2"])
    t7 = theta7_effective(th, friction, beta)
    cb = beta if friction == "coulomb_linearized" else None
    A = internal_matrix(th, d1, d2, theta7=t7)
    Qm = np.eye(3) if Q is None else np.asarray(Q, dtype=float)
    P = lyapunov(A, Qm)
    normP = float(np.linalg.norm(P, 2))
    lam_Q = float(np.min(np.linalg.eigvalsh(Qm)))

    rng = np.random.default_rng(seed)
    Z = _ball(rng, n_samples, 4, r)
    T = _box(rng, n_samples, delta)

    def F(zeta: Array, eta: Array) -> Array:
        return w1(th, d1, d2, zeta, eta, cb) + w2(th, d1, d2, zeta, eta, T[:, 0], T[:, 1])

    def sigma(z: Array) -> Array:  # eq. (23)
        return F(z[:, 3], z[:, :3]) - F(np.zeros(len(z)), z[:, :3])

    def psi(eta: Array) -> Array:  # eq. (24)
        return w1(th, d1, d2, 0.0, eta, cb) - eta @ A.T

    eta0 = (
        Z[:, :3]
        * np.minimum(1.0, r / np.maximum(np.linalg.norm(Z[:, :3], axis=1), 1e-300))[:, None]
    )
    k0 = float(np.max(_spec(_jac(sigma, Z))))
    c0 = float(np.max(_spec(_jac(psi, eta0))))
    c1 = float(np.max(np.linalg.norm(w2(th, d1, d2, 0.0, eta0, T[:, 0], T[:, 1]), axis=1)))

    off = -0.5 * eps * normP * k0
    Q0 = np.array([[eps * (lam_Q - c0 * normP), off], [off, kp]])
    lam_Q0 = float(np.min(np.linalg.eigvalsh(Q0)))
    hurwitz = bool(np.max(np.linalg.eigvals(A).real) < 0)
    p_pd = bool(np.min(np.linalg.eigvalsh(P)) > 0)
    reasons: List[str] = []
    if not hurwitz:
        reasons.append("A is not Hurwitz: (31) has no positive definite solution")
    if not p_pd:
        reasons.append("P of (31) is not positive definite")
    if lam_Q0 <= 0:
        if c0 * normP >= lam_Q:
            reasons.append(
                f"lambda_min(Q0) = {lam_Q0:.4g} <= 0 for every eps: c0 ||P|| = "
                f"{c0 * normP:.4g} >= lambda_min(Q) = {lam_Q:.4g}"
            )
        else:
            reasons.append(
                f"lambda_min(Q0) = {lam_Q0:.4g} <= 0: the coupling eps ||P|| k0 / 2 = "
                f"{-off:.4g} is too large for this eps"
            )
    g = gamma
    if g is None:
        g = 0.5 * lam_Q0 if lam_Q0 > 0 else None
    mu = b = None
    if g is not None:
        if not 0.0 < g < lam_Q0:
            reasons.append(f"gamma = {g:.4g} is not in (0, lambda_min(Q0) = {lam_Q0:.4g})")
        mu = eps * c1 * normP / g
        Pv = np.zeros((4, 4))
        Pv[:3, :3] = 0.5 * eps * P
        Pv[3, 3] = 0.5
        ev = np.linalg.eigvalsh(Pv)
        if ev[0] > 0:
            b = float(math.sqrt(ev[-1] / ev[0]) * mu)
        if b is not None and not r > b:
            reasons.append(f"r = {r:g} <= b = {b:.4g}: B_r does not contain the ultimate bound")
    return {
        "method": "k0, c0, c1 estimated by random sampling of ||d sigma/dz||, ||d Psi/d eta|| "
        "and ||w2(t, 0, eta)|| over B_r (and |dqd1|, |ddqd1| <= delta); an estimate: "
        "lower bounds on the true maxima, so mu and b are lower bounds too",
        "friction_terms": FRICTION_TERMS[friction],
        "r": float(r),
        "eps": float(eps),
        "delta": float(delta),
        "n_samples": int(n_samples),
        "seed": int(seed),
        "A": A.tolist(),
        "P": P.tolist(),
        "norm_P": normP,
        "lambda_min_Q": lam_Q,
        "k0": k0,
        "c0": c0,
        "c1": c1,
        "Q0": Q0.tolist(),
        "lambda_min_Q0": lam_Q0,
        "gamma": None if g is None else float(g),
        "mu": None if mu is None else float(mu),
        "b": b,
        "applies": not reasons,
        "reasons": reasons,
    }


def bound_feasibility(
    theta: Theta,
    delta1: float,
    delta2: float,
    ddqd1_max: float,
    beta: float = 100.0,
    friction: str = "viscous",
) -> Dict[str, Any]:
    """A necessary condition of Proposition 1's bound, for every Q, eps, gamma and r (exact, no sampling).

    For an eigenvector v of A with Re(lambda) = -alpha (the slowest mode),
    (31) gives v*(PA + A^T P)v = 2 Re(lambda) v*Pv = -2 v*Qv, hence
    ||P|| >= lambda_min(Q) / alpha.  lambda_min(Q0) > 0 needs
    lambda_min(Q) > c0 ||P||, so gamma < lambda_min(Q0) <= eps lambda_min(Q)
    and b >= mu = eps c1 ||P|| / gamma > c1 / alpha.  With
    c1 >= ||w2(t, 0, 0)|| = (theta3/theta4) max|ddqd1| (eq. 62 at eta = 0):
    b > b_lower = (theta3/theta4) max|ddqd1| / alpha.  The bound needs
    r > b and r < arccos(theta4/theta3) (H of (16) invertible), so it can
    apply only if b_lower < arccos(theta4/theta3); likewise it needs
    c0(r) < alpha.
    """
    th = theta_array(theta)
    A = internal_matrix(th, delta1, delta2, theta7=theta7_effective(th, friction, beta))
    alpha = float(-np.max(np.linalg.eigvals(A).real))
    region = fl_region_q2(th)
    if alpha <= 0:
        return {
            "alpha": alpha,
            "c1_lower": None,
            "b_lower": None,
            "r_max": region,
            "feasible": False,
            "friction_terms": FRICTION_TERMS[friction],
            "reason": "A is not Hurwitz",
        }
    c1_lower = float(th[2] / th[3] * abs(ddqd1_max))
    b_lower = c1_lower / alpha
    ok = b_lower < region
    return {
        "alpha": alpha,
        "c1_lower": c1_lower,
        "b_lower": b_lower,
        "r_max": region,
        "feasible": bool(ok),
        "friction_terms": FRICTION_TERMS[friction],
        "reason": (
            f"b > (theta3/theta4) max|ddqd1| / alpha = {b_lower:.4f} rad "
            + ("<" if ok else ">=")
            + f" arccos(theta4/theta3) = {region:.4f} rad"
        ),
    }
