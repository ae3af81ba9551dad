"""Analysis tools for the controllers of Aguilar-Avelar & Moreno-Valenzuela
(IEEE/ASME TMECH 21(1), 2016): validity regions, the internal dynamics of
tau_fl and its tuning condition, the linearised error dynamics and pole
placement for tau_pid, an estimate of the ultimate bound, and the checks of
a configuration.  numpy only.

Conventions (READING.md): e = q_d - q with q_d2 = 0, x = [e1, e2, de1, de2],
eta = [e1, e2, (theta3/theta4) cos(e2) de1 + de2] and zeta1 = y (eq. 16).
``theta`` is the sequence theta1..theta9 of Table I (index i-1 holds theta_i).

Which friction terms a result includes is always said (``friction_terms``):

* ``"viscous"``: the paper's Appendix A.  w13 of (61) and A of (64) keep the
  pendulum's viscous friction theta7 but drop its Coulomb term
  theta9 tanh(beta dq2).
* ``"coulomb_linearized"``: the Coulomb term linearised at dq2 = 0,
  theta9 tanh(beta v) ~ theta9 beta v, which adds theta9 beta to theta7.
  Since theta7 enters A only through the products of (64), A, kappa1 and
  kappa2 of this variant are eqs. (64)-(66) with theta7 replaced by
  theta7 + theta9 beta (and the tests check that A against a finite-
  difference Jacobian of the full model with tanh friction).  The
  linearisation only holds for |dq2| << 1/beta (0.01 rad/s for beta = 100).

A finding the paper does not state: Routh-Hurwitz for the cubic
det(sI - A) = s^3 + c2 s^2 + c1 s + c0 of (64) gives c2 = G20 (Delta2 -
kappa1), c1 = G10 (theta5 - theta7 Delta1) / theta4 and c0 = G10 theta5
Delta1 / theta4, with G10, G20 > 0 for theta3 > theta4.  Conditions (65) and
(66) (c2 > 0, c2 c1 > c0) are therefore sufficient only while
Delta1 < theta5 / theta7 (c1 > 0); for Delta1 >= theta5 / theta7, A is not
Hurwitz for any Delta2 and (67) fails.  With Table I that bound is 725 1/s
(irrelevant), but with the linearised Coulomb term it is 0.58 1/s, so the
paper's Delta1 = 6 gives an A with a positive real eigenvalue.  The Hurwitz
verdicts here come from the eigenvalues, not from (66) alone.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

__all__ = [
    "FRICTION_TERMS",
    "LIN_FRICTION_TERMS",
    "fl_region_q2",
    "gz_sum",
    "ot_singular_q2",
    "g_origin",
    "internal_matrix",
    "kappa1",
    "kappa2",
    "routh_cubic",
    "internal_dynamics",
    "w1",
    "w2",
    "linearize_error_dynamics",
    "check_conjugate_pairs",
    "place_poles",
    "place_pid",
    "closed_loop_eigenvalues",
    "lyapunov",
    "ultimate_bound",
    "bound_feasibility",
    "tuning_checks",
    "eig_pairs",
]

Theta = Sequence[float]
Array = np.ndarray

#: what each friction option of :func:`internal_dynamics` includes.
FRICTION_TERMS: Dict[str, str] = {
    "viscous": "viscous theta7 dq2 only, as eqs. (61)/(64) of the paper; "
               "the Coulomb term theta9 tanh(beta dq2) is not included",
    "coulomb_linearized": "viscous theta7 dq2 plus the Coulomb term linearised at dq2 = 0 "
                          "(theta9 tanh(beta dq2) ~ theta9 beta dq2): theta7 -> theta7 + theta9 beta "
                          "in (64)-(66); valid only for |dq2| << 1/beta",
}

#: what each friction option of :func:`linearize_error_dynamics` includes.
LIN_FRICTION_TERMS: Dict[str, str] = {
    "none": "no friction: theta6..theta9 set to zero",
    "viscous": "viscous theta6 dq1, theta7 dq2 (Table I); Coulomb terms not included",
    "full": "viscous plus the Coulomb terms linearised at dq = 0: damping "
            "theta6 + theta8 beta, theta7 + theta9 beta; valid only for |dq| << 1/beta",
}


def _th(theta: Theta) -> Array:
    th = np.asarray(theta, dtype=float).reshape(-1)
    if th.shape != (9,):
        raise ValueError(f"theta must hold theta1..theta9, got {th.shape[0]} values")
    return th


def eig_pairs(values: Sequence[complex]) -> List[List[float]]:
    """Eigenvalues as JSON-friendly [re, im] pairs, sorted by real part then imaginary."""
    vals = sorted((complex(v) for v in values), key=lambda v: (round(v.real, 12), v.imag))
    return [[float(v.real), float(v.imag)] for v in vals]


# ---------------------------------------------------------------------------
# Validity regions, eq. (14) and eq. (56)
# ---------------------------------------------------------------------------


def fl_region_q2(theta: Theta) -> float:
    """|q2| bound of the validity region of tau_fl, eq. (14): arccos(theta4/theta3).

    g_z1 + g_z2 = (theta4 - theta3 cos q2) / det M(q) (eq. 4), negative for
    |q2| < arccos(theta4/theta3) and zero on that boundary, where tau_fl (11)
    is singular.  If theta4 > theta3 the sum never vanishes and pi is
    returned (the whole circle); 0.7839 rad with Table I.
    """
    th = _th(theta)
    ratio = th[3] / th[2]
    if ratio > 1.0:
        return math.pi
    return math.acos(ratio)


def gz_sum(theta: Theta, q2: Any) -> Array:
    """g_z1(q2) + g_z2(q2) of eq. (4) over an array of q2 (the denominator of (11), negated)."""
    th = _th(theta)
    q2 = np.asarray(q2, dtype=float)
    s, c = np.sin(q2), np.cos(q2)
    det = (th[0] + th[1] * s * s) * th[3] - (th[2] * c) ** 2
    return (th[3] - th[2] * c) / det


def ot_singular_q2(theta: Theta, r_star: float, h: float, variant: str = "printed") -> Optional[float]:
    """|q2| where the denominator of G(q2) in eq. (56) vanishes, or None if never.

    Denominator theta3 h cos^2 q2 - th r*, th = theta2 as printed (``"printed"``)
    or theta4 (``"exact"``, see README).  Zero at cos^2 q2 = th r* / (theta3 h),
    which exists iff th r* <= theta3 h.  0.537 rad (printed) with Table I and
    the gains of Sec. VI.
    """
    th = _th(theta)
    if variant not in ("printed", "exact"):
        raise ValueError(f"variant must be 'printed' or 'exact', got {variant!r}")
    th_den = th[1] if variant == "printed" else th[3]
    ratio = th_den * r_star / (th[2] * h)
    if ratio > 1.0:
        return None
    return math.acos(math.sqrt(ratio))


# ---------------------------------------------------------------------------
# Internal dynamics of tau_fl, eqs. (16)-(24), (61)-(67)
# ---------------------------------------------------------------------------


def g_origin(theta: Theta) -> Tuple[float, float]:
    """(G10, G20) of Appendix A as printed: G10 = -theta4/(theta4 - theta3), G20 = -theta3/(theta4 - theta3).

    G20 = G2(0) of eq. (17); the printed G10 is -G1(0) (READING.md), and (64)
    is correct with it.
    """
    th = _th(theta)
    d = th[3] - th[2]
    return -th[3] / d, -th[2] / d


def _theta7(theta: Theta, friction: str, beta: float) -> float:
    th = _th(theta)
    if friction == "viscous":
        return float(th[6])
    if friction == "coulomb_linearized":
        return float(th[6] + th[8] * beta)
    raise ValueError(f"friction must be one of {sorted(FRICTION_TERMS)}, got {friction!r}")


def internal_matrix(theta: Theta, delta1: float, delta2: float, theta7: Optional[float] = None) -> Array:
    """A of eq. (64) (= eq. (22), the Jacobian of w1(0, eta) at eta = 0).

    ``theta7`` overrides theta7 of ``theta`` (theta7 + theta9 beta for the
    linearised Coulomb term).
    """
    th = _th(theta)
    t4, t5 = th[3], th[4]
    t7 = th[6] if theta7 is None else float(theta7)
    G10, G20 = g_origin(th)
    return np.array([
        [delta1 * G10, delta2 * G10, G10],
        [-delta1 * G20, -delta2 * G20, -G10],
        [t7 * delta1 * G20 / t4, (t5 + t7 * delta2 * G20) / t4, t7 * G10 / t4],
    ])


def kappa1(theta: Theta, delta1: float, theta7: Optional[float] = None) -> float:
    """kappa1 of eq. (65): (Delta1 G10 + theta7 G10 / theta4) / G20."""
    th = _th(theta)
    t7 = th[6] if theta7 is None else float(theta7)
    G10, G20 = g_origin(th)
    return float((delta1 * G10 + t7 * G10 / th[3]) / G20)


def kappa2(theta: Theta, delta1: float, theta7: Optional[float] = None) -> Optional[float]:
    """kappa2 of eq. (66); None where its denominator G20 (theta7 Delta1 - theta5) vanishes.

    Delta2 > kappa2 is the Hurwitz condition c2 c1 > c0 only while
    Delta1 < theta5 / theta7 (see the module docstring).
    """
    th = _th(theta)
    t4, t5 = th[3], th[4]
    t7 = th[6] if theta7 is None else float(theta7)
    G10, G20 = g_origin(th)
    den = G20 * t7 * delta1 - G20 * t5
    if den == 0.0:
        return None
    num = G10 * t7 * delta1 ** 2 + (G10 * t7 ** 2 / t4 - G10 * t5 - t5) * delta1
    return float(num / den - G10 * t5 * t7 / t4 / den)


def routh_cubic(A: Array) -> Dict[str, Any]:
    """Routh-Hurwitz of det(sI - A) = s^3 + c2 s^2 + c1 s + c0 for a 3x3 A."""
    A = np.asarray(A, dtype=float)
    c = np.real(np.poly(A))
    c2, c1, c0 = float(c[1]), float(c[2]), float(c[3])
    return {"c2": c2, "c1": c1, "c0": c0,
            "c2_pos": c2 > 0, "c1_pos": c1 > 0, "c0_pos": c0 > 0, "c2c1_gt_c0": c2 * c1 > c0,
            "hurwitz": c2 > 0 and c1 > 0 and c0 > 0 and c2 * c1 > c0}


def internal_dynamics(theta: Theta, delta1: float, delta2: float, friction: str = "viscous",
                      beta: float = 100.0) -> Dict[str, Any]:
    """A of eq. (64), its eigenvalues, kappa1 (65), kappa2 (66) and the Hurwitz verdict.

    ``friction``: ``"viscous"`` (the paper's (64)) or ``"coulomb_linearized"``
    (theta7 -> theta7 + theta9 beta, see :data:`FRICTION_TERMS`).  ``hurwitz``
    is max Re eig(A) < 0.  ``delta1_max`` = theta5 / theta7 (effective) is the
    bound below which (65)-(66) are the complete Hurwitz conditions
    (``kappa_conditions_sufficient``); ``routh`` holds the cubic's
    coefficients.  JSON-serialisable.
    """
    th = _th(theta)
    t7 = _theta7(th, friction, beta)
    A = internal_matrix(th, delta1, delta2, theta7=t7)
    eig = np.linalg.eigvals(A)
    G10, G20 = g_origin(th)
    delta1_max = float(th[4] / t7)
    return {
        "friction": friction,
        "friction_terms": FRICTION_TERMS[friction],
        "theta7_eff": t7,
        "delta1": float(delta1),
        "delta2": float(delta2),
        "G10": float(G10),
        "G20": float(G20),
        "A": A.tolist(),
        "eigenvalues": eig_pairs(eig),
        "max_real_eig": float(np.max(eig.real)),
        "kappa1": kappa1(th, delta1, t7),
        "kappa2": kappa2(th, delta1, t7),
        "delta1_max": delta1_max,
        "kappa_conditions_sufficient": bool(delta1 < delta1_max),
        "routh": routh_cubic(A),
        "hurwitz": bool(np.max(eig.real) < 0.0),
    }


def _G12(th: Array, eta2: Array) -> Tuple[Array, Array]:
    """G1, G2 of eq. (17) at q2 = -eta2 (both even in q2)."""
    c = np.cos(eta2)
    den = th[3] - th[2] * c
    return th[3] / den, -th[2] * c / den


def _eta_rates(th: Array, delta1: float, delta2: float, zeta1: Array, eta: Array) -> Tuple[Array, Array]:
    """deta1/dt = de1 and deta2/dt = de2 from the inverse transformation (17): w11, w12 of (61)."""
    G1, G2 = _G12(th, eta[..., 1])
    s = delta1 * eta[..., 0] + delta2 * eta[..., 1] - zeta1
    return -G1 * (s + eta[..., 2]), -G2 * s + G1 * eta[..., 2]


def w1(theta: Theta, delta1: float, delta2: float, zeta1: Any, eta: Any,
       coulomb_beta: Optional[float] = None) -> Array:
    """w1(zeta1, eta) of eq. (61), vectorised over the leading axes of ``eta`` (..., 3).

    w11 = -G1 (Delta1 eta1 + Delta2 eta2 + eta3 - zeta1), w12 = -G2 (Delta1 eta1
    + Delta2 eta2 - zeta1) + G1 eta3 (the printed forms, with G1, G2 of (17)),
    w13 = -(theta3/theta4) sin(eta2) w11 w12 + theta2/(2 theta4) sin(2 eta2) w11^2
    + (theta5/theta4) sin(eta2) - (theta7/theta4) w12.  With ``coulomb_beta``
    the pendulum's Coulomb term -(theta9/theta4) tanh(beta w12), which (61)
    drops, is added.
    """
    th = _th(theta)
    eta = np.asarray(eta, dtype=float)
    zeta1 = np.asarray(zeta1, dtype=float)
    d1, d2 = _eta_rates(th, delta1, delta2, zeta1, eta)
    e2 = eta[..., 1]
    w13 = (-(th[2] / th[3]) * np.sin(e2) * d1 * d2
           + th[1] / (2.0 * th[3]) * np.sin(2.0 * e2) * d1 ** 2
           + th[4] / th[3] * np.sin(e2)
           - th[6] / th[3] * d2)
    if coulomb_beta is not None:
        w13 = w13 - th[8] / th[3] * np.tanh(coulomb_beta * d2)
    return np.stack([d1, d2, w13], axis=-1)


def w2(theta: Theta, delta1: float, delta2: float, zeta1: Any, eta: Any, dqd1: Any, ddqd1: Any) -> Array:
    """w2(t, zeta1, eta) of eq. (62): [0, 0, w23], vectorised like :func:`w1`.

    w23 = (theta3/theta4) cos(eta2) ddqd1 + theta2/(2 theta4) sin(2 eta2) dqd1^2
    - (theta2/theta4) sin(2 eta2) dqd1 w11.
    """
    th = _th(theta)
    eta = np.asarray(eta, dtype=float)
    zeta1 = np.asarray(zeta1, dtype=float)
    dqd1 = np.asarray(dqd1, dtype=float)
    ddqd1 = np.asarray(ddqd1, dtype=float)
    d1, _ = _eta_rates(th, delta1, delta2, zeta1, eta)
    e2 = eta[..., 1]
    w23 = (th[2] / th[3] * np.cos(e2) * ddqd1
           + th[1] / (2.0 * th[3]) * np.sin(2.0 * e2) * dqd1 ** 2
           - th[1] / th[3] * np.sin(2.0 * e2) * dqd1 * d1)
    zero = np.zeros_like(w23)
    return np.stack([zero, zero, w23], axis=-1)


# ---------------------------------------------------------------------------
# Linearised error dynamics (6), (50)-(51), and pole placement for tau_pid
# ---------------------------------------------------------------------------


def linearize_error_dynamics(theta: Theta, beta: float = 100.0,
                             friction: str = "viscous") -> Tuple[Array, Array]:
    """(A_lin, B) of the open-loop error dynamics (6) at x = 0, q_d = 0: eq. (51) is A_lin - B K_PD.

    Analytic Jacobian (the tests check it against finite differences of the
    model): with q = -e, dq = -de, dx/dt = -[dq; ddq] and
    ddq = M^-1 [-C dq - g - f_v - f_c] + g_z tau.  At the origin C dq is
    quadratic and the derivative of M^-1 multiplies a zero vector, so

        A_lin = [[0, I], [M0^-1 Kg, -M0^-1 D]],   B = g(0) = [0, 0, -g_z1(0), -g_z2(0)]^T

    with M0 = M(0) = [[theta1, theta3], [theta3, theta4]], Kg = [[0, 0], [0, theta5]]
    and D the linearised damping of ``friction`` (:data:`LIN_FRICTION_TERMS`):
    ``"none"`` 0, ``"viscous"`` diag(theta6, theta7), ``"full"``
    diag(theta6 + theta8 beta, theta7 + theta9 beta).
    """
    th = _th(theta)
    if friction == "none":
        D = np.zeros((2, 2))
    elif friction == "viscous":
        D = np.diag([th[5], th[6]])
    elif friction == "full":
        D = np.diag([th[5] + th[7] * beta, th[6] + th[8] * beta])
    else:
        raise ValueError(f"friction must be one of {sorted(LIN_FRICTION_TERMS)}, got {friction!r}")
    M0 = np.array([[th[0], th[2]], [th[2], th[3]]])
    Mi = np.linalg.inv(M0)
    Kg = np.array([[0.0, 0.0], [0.0, th[4]]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [Mi @ Kg, -Mi @ D]])
    B = np.concatenate([[0.0, 0.0], -Mi[:, 0]]).reshape(4, 1)
    return A, B


def check_conjugate_pairs(poles: Sequence[complex]) -> Array:
    """The poles as a complex array; ValueError unless complex ones come in conjugate pairs."""
    p = np.asarray([complex(v) for v in poles])
    scale = max(1.0, float(np.max(np.abs(p)))) if p.size else 1.0
    rest = list(p)
    while rest:
        v = rest.pop(0)
        if abs(v.imag) <= 1e-12 * scale:
            continue
        match = [i for i, u in enumerate(rest) if abs(u - v.conjugate()) <= 1e-9 * scale]
        if not match:
            raise ValueError(f"complex pole {v} has no conjugate partner {v.conjugate()} "
                             "(give complex poles in conjugate pairs)")
        rest.pop(match[0])
    return p


def place_poles(A: Array, B: Array, poles: Sequence[complex]) -> Array:
    """K with eig(A - B K) = poles for a single input B (n x 1), by Ackermann's formula.

    K = [0 ... 0 1] Co^-1 phi(A), Co = [B, AB, ..., A^(n-1) B] and phi the
    monic polynomial with the given roots.  Complex poles must come in
    conjugate pairs (ValueError otherwise); an uncontrollable pair is a
    ValueError too.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(-1, 1)
    n = A.shape[0]
    p = check_conjugate_pairs(poles)
    if p.size != n:
        raise ValueError(f"need {n} poles for a {n}-state system, got {p.size}")
    Co = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(n)])
    if np.linalg.matrix_rank(Co) < n:
        raise ValueError("(A, B) is not controllable: the poles cannot be placed")
    coeffs = np.real(np.poly(p))
    phi = sum(coeffs[i] * np.linalg.matrix_power(A, n - i) for i in range(n + 1))
    last = np.zeros(n)
    last[-1] = 1.0
    return np.linalg.solve(Co.T, last) @ phi


def place_pid(poles: Sequence[complex], theta: Theta, beta: float = 100.0,
              friction: str = "viscous") -> Array:
    """K_PD = [kp1, kp2, kd1, kd2] of eq. (49), tau = -K_PD x, with eig(A_lin - B K_PD) = poles (50)-(51).

    A_lin, B from :func:`linearize_error_dynamics`.  For the paper's poles
    -7, -5, -5 +- 5j and Table I this gives [1.6157, 8.0688, 0.8876, 1.1776]
    with ``"viscous"``, [1.6157, 8.0355, 0.8771, 1.1784] with ``"none"`` and
    [1.6157, 179.75, 5.537, 0.2275] with ``"full"``.  The paper's
    [1.62, 8.1, 0.89, 1.18] is the viscous placement rounded (kp2 to two
    digits); ``"none"`` misses kd1 (0.88) and ``"full"`` is far off.
    """
    A, B = linearize_error_dynamics(theta, beta, friction)
    return place_poles(A, B, poles)


def closed_loop_eigenvalues(theta: Theta, k_pd: Sequence[float], beta: float = 100.0,
                            friction: str = "viscous") -> Array:
    """Eigenvalues of A_lin - B K_PD, eq. (51)."""
    A, B = linearize_error_dynamics(theta, beta, friction)
    K = np.asarray(k_pd, dtype=float).reshape(1, 4)
    return np.linalg.eigvals(A - B @ K)


# ---------------------------------------------------------------------------
# Ultimate bound, eqs. (25)-(45)
# ---------------------------------------------------------------------------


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


def ultimate_bound(theta: Theta, beta: float, gains: Mapping[str, float], r: float,
                   Q: Optional[Any] = None, eps: float = 1.0, gamma: Optional[float] = None,
                   delta: float = 1.0, n_samples: int = 4000, seed: int = 0,
                   friction: str = "viscous") -> Dict[str, Any]:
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
    th = _th(theta)
    region = fl_region_q2(th)
    if not 0.0 < r < region:
        raise ValueError(f"r must lie in (0, arccos(theta4/theta3) = {region:.4f}) rad so that "
                         "H of (16) stays invertible on B_r")
    kp, d1, d2 = float(gains["kp"]), float(gains["delta1"]), float(gains["delta2"])
    t7 = _theta7(th, friction, beta)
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

    eta0 = Z[:, :3] * np.minimum(1.0, r / np.maximum(np.linalg.norm(Z[:, :3], axis=1), 1e-300))[:, None]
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
            reasons.append(f"lambda_min(Q0) = {lam_Q0:.4g} <= 0 for every eps: c0 ||P|| = "
                           f"{c0 * normP:.4g} >= lambda_min(Q) = {lam_Q:.4g}")
        else:
            reasons.append(f"lambda_min(Q0) = {lam_Q0:.4g} <= 0: the coupling eps ||P|| k0 / 2 = "
                           f"{-off:.4g} is too large for this eps")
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
        "r": float(r), "eps": float(eps), "delta": float(delta),
        "n_samples": int(n_samples), "seed": int(seed),
        "A": A.tolist(), "P": P.tolist(), "norm_P": normP, "lambda_min_Q": lam_Q,
        "k0": k0, "c0": c0, "c1": c1,
        "Q0": Q0.tolist(), "lambda_min_Q0": lam_Q0,
        "gamma": None if g is None else float(g),
        "mu": None if mu is None else float(mu), "b": b,
        "applies": not reasons, "reasons": reasons,
    }


def bound_feasibility(theta: Theta, delta1: float, delta2: float, ddqd1_max: float,
                      beta: float = 100.0, friction: str = "viscous") -> Dict[str, Any]:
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
    th = _th(theta)
    A = internal_matrix(th, delta1, delta2, theta7=_theta7(th, friction, beta))
    alpha = float(-np.max(np.linalg.eigvals(A).real))
    region = fl_region_q2(th)
    if alpha <= 0:
        return {"alpha": alpha, "c1_lower": None, "b_lower": None, "r_max": region, "feasible": False,
                "friction_terms": FRICTION_TERMS[friction],
                "reason": "A is not Hurwitz"}
    c1_lower = float(th[2] / th[3] * abs(ddqd1_max))
    b_lower = c1_lower / alpha
    ok = b_lower < region
    return {"alpha": alpha, "c1_lower": c1_lower, "b_lower": b_lower, "r_max": region,
            "feasible": bool(ok), "friction_terms": FRICTION_TERMS[friction],
            "reason": (f"b > (theta3/theta4) max|ddqd1| / alpha = {b_lower:.4f} rad "
                       + ("<" if ok else ">=") + f" arccos(theta4/theta3) = {region:.4f} rad")}


# ---------------------------------------------------------------------------
# Checks of a configuration
# ---------------------------------------------------------------------------


def _theta_cfg(cfg: Mapping[str, Any]) -> List[float]:
    return [float(cfg["model"][f"theta{i}"]) for i in range(1, 10)]


def _fl_checks(cfg: Mapping[str, Any], th: List[float], beta: float, q2_lim: float) -> Dict[str, Any]:
    fl = cfg["controller"]["fl"]
    d1, d2 = float(fl["delta1"]), float(fl["delta2"])
    out: Dict[str, Any] = {}
    visc = internal_dynamics(th, d1, d2, "viscous", beta)
    coul = internal_dynamics(th, d1, d2, "coulomb_linearized", beta)
    region = fl_region_q2(th)
    out.update({
        "kappa1": visc["kappa1"], "kappa2": visc["kappa2"],
        "A_eigenvalues": visc["eigenvalues"], "hurwitz": visc["hurwitz"],
        "delta1_max": visc["delta1_max"], "friction_terms": visc["friction_terms"],
        "A": visc["A"],
        "region_q2_rad": region, "q2_limit_rad": q2_lim, "q2_limit_ok": bool(q2_lim < region),
        "coulomb_linearized": {k: coul[k] for k in ("kappa1", "kappa2", "hurwitz", "delta1_max",
                                                    "theta7_eff", "friction_terms", "A")}
        | {"A_eigenvalues": coul["eigenvalues"]},
    })
    v: List[str] = []
    for name, res in (("viscous (paper's (64))", visc), ("Coulomb linearised", coul)):
        k2 = res["kappa2"]
        k2s = "undefined" if k2 is None else f"{k2:.4f}"
        cmp = ">" if k2 is not None and d2 > k2 else "<="
        head = f"{name}: Δ2 = {d2:g} {cmp} κ2 = {k2s} (κ1 = {res['kappa1']:.4f})"
        if res["hurwitz"]:
            v.append(f"{head}: A is Hurwitz (tuning condition (48) holds), "
                     f"max Re eig = {res['max_real_eig']:.4f}")
        elif not res["kappa_conditions_sufficient"]:
            v.append(f"{head}: A is NOT Hurwitz for any Δ2: Δ1 = {d1:g} >= θ5/θ7 = "
                     f"{res['delta1_max']:.4g} makes the s¹ Routh coefficient negative "
                     f"(max Re eig = {res['max_real_eig']:.4f})")
        else:
            v.append(f"{head}: A is NOT Hurwitz (max Re eig = {res['max_real_eig']:.4f}); "
                     "raise Δ2 above κ2")
    v.append(f"validity region (14): |q2| < arccos(θ4/θ3) = {region:.4f} rad; safety q2 limit "
             f"{q2_lim:g} rad is {'inside' if q2_lim < region else 'NOT inside'} it")
    out["verdicts"] = v
    return out


def _ot_checks(cfg: Mapping[str, Any], th: List[float], q2_lim: float) -> Dict[str, Any]:
    ot = cfg["controller"]["ot"]
    sing = ot_singular_q2(th, float(ot["r_star"]), float(ot["h"]), ot["variant"])
    other = "exact" if ot["variant"] == "printed" else "printed"
    sing_other = ot_singular_q2(th, float(ot["r_star"]), float(ot["h"]), other)
    ok = sing is None or q2_lim < sing
    v = [f"tau_ot ({ot['variant']}): G(q2) of (56) is singular at |q2| = "
         + (f"{sing:.4f} rad" if sing is not None else "never")
         + f"; safety q2 limit {q2_lim:g} rad is {'below' if ok else 'NOT below'} it"]
    return {"variant": ot["variant"], "singular_q2_rad": sing,
            f"singular_q2_rad_{other}": sing_other,
            "q2_limit_rad": q2_lim, "q2_limit_ok": bool(ok), "verdicts": v}


def _pid_checks(cfg: Mapping[str, Any], th: List[float], beta: float) -> Dict[str, Any]:
    k_pd = [float(k) for k in cfg["controller"]["pid"]["k_pd"]]
    out: Dict[str, Any] = {"k_pd": k_pd, "closed_loop": {}, "verdicts": []}
    for fr in ("none", "viscous", "full"):
        eig = closed_loop_eigenvalues(th, k_pd, beta, fr)
        hur = bool(np.max(eig.real) < 0)
        out["closed_loop"][fr] = {"eigenvalues": eig_pairs(eig), "hurwitz": hur,
                                  "friction_terms": LIN_FRICTION_TERMS[fr]}
        poles = ", ".join(f"{complex(a, b):.3f}".strip("()") for a, b in eig_pairs(eig))
        out["verdicts"].append(f"PD part, linearisation with friction '{fr}': poles of "
                               f"A_lin - B K_PD (51) = {poles}: {'Hurwitz' if hur else 'NOT Hurwitz'}")
    return out


def tuning_checks(cfg: Mapping[str, Any]) -> Dict[str, Any]:
    """The checks of the configured controller, JSON-serialisable, with ``verdicts`` lines.

    fl: ``kappa1``, ``kappa2``, ``A_eigenvalues`` ([re, im] pairs), ``hurwitz``
    (paper's (64), viscous), ``region_q2_rad`` (eq. 14), ``q2_limit_ok``
    (safety.q2_limit_rad < region), ``friction_terms`` and the same under
    ``coulomb_linearized``.  ot: ``singular_q2_rad`` (None if never),
    ``q2_limit_ok``.  pid: ``closed_loop[friction]`` eigenvalues of
    A_lin - B K_PD and ``hurwitz`` for friction none, viscous, full.
    """
    th = _theta_cfg(cfg)
    beta = float(cfg["model"]["beta"])
    kind = cfg["controller"]["kind"]
    q2_lim = float(cfg["safety"]["q2_limit_rad"])
    if kind == "fl":
        body = _fl_checks(cfg, th, beta, q2_lim)
    elif kind == "ot":
        body = _ot_checks(cfg, th, q2_lim)
    elif kind == "pid":
        body = _pid_checks(cfg, th, beta)
    else:
        A, _ = linearize_error_dynamics(th, beta, "viscous")
        eig = np.linalg.eigvals(A)
        body = {"open_loop_eigenvalues": eig_pairs(eig),
                "verdicts": [f"no controller: the open loop (viscous) has max Re eig = "
                             f"{float(np.max(eig.real)):.4f} (the upright pendulum is unstable)"]}
    return {"controller": kind, **body}
