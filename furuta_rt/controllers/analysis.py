"""Analysis tools for the controllers of Aguilar-Avelar & Moreno-Valenzuela
(IEEE/ASME TMECH 21(1), 2016): validity regions, the internal dynamics of
tau_fl and its tuning condition, the linearised error dynamics and pole
placement for tau_pid.  numpy only.  The ultimate bound is in
:mod:`furuta_rt.study.bound`, the checks of a configuration in
:mod:`furuta_rt.controllers.tuning`.

Conventions (docs/conventions.md): e = q_d - q with q_d2 = 0, x = [e1, e2, de1, de2],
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
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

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
    "eig_pairs",
]

Theta = Union[Sequence[float], np.ndarray]  # theta1..theta9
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


def theta_array(theta: Theta) -> Array:
    th = np.asarray(theta, dtype=float).reshape(-1)
    if th.shape != (9,):
        raise ValueError(f"theta must hold theta1..theta9, got {th.shape[0]} values")
    return th


def eig_pairs(values: Union[Sequence[complex], np.ndarray]) -> List[List[float]]:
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
    th = theta_array(theta)
    ratio = th[3] / th[2]
    if ratio > 1.0:
        return math.pi
    return math.acos(ratio)


def gz_sum(theta: Theta, q2: Any) -> Array:
    """g_z1(q2) + g_z2(q2) of eq. (4) over an array of q2 (the denominator of (11), negated)."""
    th = theta_array(theta)
    q2 = np.asarray(q2, dtype=float)
    s, c = np.sin(q2), np.cos(q2)
    det = (th[0] + th[1] * s * s) * th[3] - (th[2] * c) ** 2
    return (th[3] - th[2] * c) / det


def ot_singular_q2(
    theta: Theta, r_star: float, h: float, variant: str = "printed"
) -> Optional[float]:
    """|q2| where the denominator of G(q2) in eq. (56) vanishes, or None if never.

    Denominator theta3 h cos^2 q2 - th r*, th = theta2 as printed (``"printed"``)
    or theta4 (``"exact"``, see docs/conventions.md).  Zero at cos^2 q2 = th r* / (theta3 h),
    which exists iff th r* <= theta3 h.  0.537 rad (printed) with Table I and
    the gains of Sec. VI.
    """
    th = theta_array(theta)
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

    G20 = G2(0) of eq. (17); the printed G10 is -G1(0) (docs/conventions.md), and (64)
    is correct with it.
    """
    th = theta_array(theta)
    d = th[3] - th[2]
    return -th[3] / d, -th[2] / d


def theta7_effective(theta: Theta, friction: str, beta: float) -> float:
    th = theta_array(theta)
    if friction == "viscous":
        return float(th[6])
    if friction == "coulomb_linearized":
        return float(th[6] + th[8] * beta)
    raise ValueError(f"friction must be one of {sorted(FRICTION_TERMS)}, got {friction!r}")


def internal_matrix(
    theta: Theta, delta1: float, delta2: float, theta7: Optional[float] = None
) -> Array:
    """A of eq. (64) (= eq. (22), the Jacobian of w1(0, eta) at eta = 0).

    ``theta7`` overrides theta7 of ``theta`` (theta7 + theta9 beta for the
    linearised Coulomb term).
    """
    th = theta_array(theta)
    t4, t5 = th[3], th[4]
    t7 = th[6] if theta7 is None else float(theta7)
    G10, G20 = g_origin(th)
    return np.array(
        [
            [delta1 * G10, delta2 * G10, G10],
            [-delta1 * G20, -delta2 * G20, -G10],
            [t7 * delta1 * G20 / t4, (t5 + t7 * delta2 * G20) / t4, t7 * G10 / t4],
        ]
    )


def kappa1(theta: Theta, delta1: float, theta7: Optional[float] = None) -> float:
    """kappa1 of eq. (65): (Delta1 G10 + theta7 G10 / theta4) / G20."""
    th = theta_array(theta)
    t7 = th[6] if theta7 is None else float(theta7)
    G10, G20 = g_origin(th)
    return float((delta1 * G10 + t7 * G10 / th[3]) / G20)


def kappa2(theta: Theta, delta1: float, theta7: Optional[float] = None) -> Optional[float]:
    """kappa2 of eq. (66); None where its denominator G20 (theta7 Delta1 - theta5) vanishes.

    Delta2 > kappa2 is the Hurwitz condition c2 c1 > c0 only while
    Delta1 < theta5 / theta7 (see the module docstring).
    """
    th = theta_array(theta)
    t4, t5 = th[3], th[4]
    t7 = th[6] if theta7 is None else float(theta7)
    G10, G20 = g_origin(th)
    den = G20 * t7 * delta1 - G20 * t5
    if den == 0.0:
        return None
    num = G10 * t7 * delta1**2 + (G10 * t7**2 / t4 - G10 * t5 - t5) * delta1
    return float(num / den - G10 * t5 * t7 / t4 / den)


def routh_cubic(A: Array) -> Dict[str, Any]:
    """Routh-Hurwitz of det(sI - A) = s^3 + c2 s^2 + c1 s + c0 for a 3x3 A."""
    A = np.asarray(A, dtype=float)
    c = np.real(np.poly(A))
    c2, c1, c0 = float(c[1]), float(c[2]), float(c[3])
    return {
        "c2": c2,
        "c1": c1,
        "c0": c0,
        "c2_pos": c2 > 0,
        "c1_pos": c1 > 0,
        "c0_pos": c0 > 0,
        "c2c1_gt_c0": c2 * c1 > c0,
        "hurwitz": c2 > 0 and c1 > 0 and c0 > 0 and c2 * c1 > c0,
    }


def internal_dynamics(
    theta: Theta, delta1: float, delta2: float, friction: str = "viscous", beta: float = 100.0
) -> Dict[str, Any]:
    """A of eq. (64), its eigenvalues, kappa1 (65), kappa2 (66) and the Hurwitz verdict.

    ``friction``: ``"viscous"`` (the paper's (64)) or ``"coulomb_linearized"``
    (theta7 -> theta7 + theta9 beta, see :data:`FRICTION_TERMS`).  ``hurwitz``
    is max Re eig(A) < 0.  ``delta1_max`` = theta5 / theta7 (effective) is the
    bound below which (65)-(66) are the complete Hurwitz conditions
    (``kappa_conditions_sufficient``); ``routh`` holds the cubic's
    coefficients.  JSON-serialisable.
    """
    th = theta_array(theta)
    t7 = theta7_effective(th, friction, beta)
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


def _eta_rates(
    th: Array, delta1: float, delta2: float, zeta1: Array, eta: Array
) -> Tuple[Array, Array]:
    """deta1/dt = de1 and deta2/dt = de2 from the inverse transformation (17): w11, w12 of (61)."""
    G1, G2 = _G12(th, eta[..., 1])
    s = delta1 * eta[..., 0] + delta2 * eta[..., 1] - zeta1
    return -G1 * (s + eta[..., 2]), -G2 * s + G1 * eta[..., 2]


def w1(
    theta: Theta,
    delta1: float,
    delta2: float,
    zeta1: Any,
    eta: Any,
    coulomb_beta: Optional[float] = None,
) -> Array:
    """w1(zeta1, eta) of eq. (61), vectorised over the leading axes of ``eta`` (..., 3).

    w11 = -G1 (Delta1 eta1 + Delta2 eta2 + eta3 - zeta1), w12 = -G2 (Delta1 eta1
    + Delta2 eta2 - zeta1) + G1 eta3 (the printed forms, with G1, G2 of (17)),
    w13 = -(theta3/theta4) sin(eta2) w11 w12 + theta2/(2 theta4) sin(2 eta2) w11^2
    + (theta5/theta4) sin(eta2) - (theta7/theta4) w12.  With ``coulomb_beta``
    the pendulum's Coulomb term -(theta9/theta4) tanh(beta w12), which (61)
    drops, is added.
    """
    th = theta_array(theta)
    eta = np.asarray(eta, dtype=float)
    zeta1 = np.asarray(zeta1, dtype=float)
    d1, d2 = _eta_rates(th, delta1, delta2, zeta1, eta)
    e2 = eta[..., 1]
    w13 = (
        -(th[2] / th[3]) * np.sin(e2) * d1 * d2
        + th[1] / (2.0 * th[3]) * np.sin(2.0 * e2) * d1**2
        + th[4] / th[3] * np.sin(e2)
        - th[6] / th[3] * d2
    )
    if coulomb_beta is not None:
        w13 = w13 - th[8] / th[3] * np.tanh(coulomb_beta * d2)
    return np.stack([d1, d2, w13], axis=-1)


def w2(
    theta: Theta, delta1: float, delta2: float, zeta1: Any, eta: Any, dqd1: Any, ddqd1: Any
) -> Array:
    """w2(t, zeta1, eta) of eq. (62): [0, 0, w23], vectorised like :func:`w1`.

    w23 = (theta3/theta4) cos(eta2) ddqd1 + theta2/(2 theta4) sin(2 eta2) dqd1^2
    - (theta2/theta4) sin(2 eta2) dqd1 w11.
    """
    th = theta_array(theta)
    eta = np.asarray(eta, dtype=float)
    zeta1 = np.asarray(zeta1, dtype=float)
    dqd1 = np.asarray(dqd1, dtype=float)
    ddqd1 = np.asarray(ddqd1, dtype=float)
    d1, _ = _eta_rates(th, delta1, delta2, zeta1, eta)
    e2 = eta[..., 1]
    w23 = (
        th[2] / th[3] * np.cos(e2) * ddqd1
        + th[1] / (2.0 * th[3]) * np.sin(2.0 * e2) * dqd1**2
        - th[1] / th[3] * np.sin(2.0 * e2) * dqd1 * d1
    )
    zero = np.zeros_like(w23)
    return np.stack([zero, zero, w23], axis=-1)


# ---------------------------------------------------------------------------
# Linearised error dynamics (6), (50)-(51), and pole placement for tau_pid
# ---------------------------------------------------------------------------


def linearize_error_dynamics(
    theta: Theta, beta: float = 100.0, friction: str = "viscous"
) -> Tuple[Array, Array]:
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
    th = theta_array(theta)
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
            raise ValueError(
                f"complex pole {v} has no conjugate partner {v.conjugate()} "
                "(give complex poles in conjugate pairs)"
            )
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


def place_pid(
    poles: Sequence[complex], theta: Theta, beta: float = 100.0, friction: str = "viscous"
) -> Array:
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


def closed_loop_eigenvalues(
    theta: Theta,
    k_pd: Union[Sequence[float], np.ndarray],
    beta: float = 100.0,
    friction: str = "viscous",
) -> Array:
    """Eigenvalues of A_lin - B K_PD, eq. (51)."""
    A, B = linearize_error_dynamics(theta, beta, friction)
    K = np.asarray(k_pd, dtype=float).reshape(1, 4)
    return np.linalg.eigvals(A - B @ K)
