"""Independent pure-numpy reference of the Furuta pendulum model and controllers.

This module is the test oracle that the C core of ``furuta_rt`` is compared
against.  It is written directly from the paper

    C. Aguilar-Avelar and J. Moreno-Valenzuela, "New Feedback
    Linearization-Based Control for Arm Trajectory Tracking of the Furuta
    Pendulum", IEEE/ASME Trans. Mechatronics 21(1), 2016,

and from docs/conventions.md beside its OCR (intended form of the garbled
equations, pinned conventions).  It shares no code with ``furuta_rt``.

Contents
--------
* model, eqs. (1)-(4): :func:`M`, :func:`C`, :func:`g`, :func:`fv`, :func:`fc`,
  :func:`fz`, :func:`gz`, :func:`accel`;
* controllers: :func:`tau_fl` (eqs. (9)-(11)), :class:`PidRef`
  (eqs. (49)-(53)), :func:`tau_ot` (eqs. (55)-(56));
* velocity estimate, eq. (60): :class:`DiffRef`, :class:`FilteredDiffRef`;
* reference, eq. (57): :func:`sine_ref`;
* plant: :func:`quantize` (encoder), :func:`rk4_step` (zero-order-hold RK4);
* closed loop: :func:`run_closed_loop`, :data:`PAPER_GAINS`;
* indexes (Tables II, III): :func:`metrics`, :func:`closed_loop_metrics`.

Conventions (docs/conventions.md): e = q_d - q with q_d2 = 0; control instants
t_k = k*T, k = 0..N; tau_k held on [t_k, t_k+1); initial state zero.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Mapping, Optional, Tuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: theta_1 .. theta_9 of Table I (theta1-4 kg m^2, theta5 N m,
#: theta6-7 N m s/rad, theta8-9 N m).  Index i-1 holds theta_i.
THETA_PAPER: FloatArray = np.array(
    [0.0619, 0.0149, 0.0185, 0.0131, 0.5076, 0.0083, 0.0007, 0.0188, 0.0087]
)

#: Slope of the smooth Coulomb friction tanh(beta*dq), Sec. VI.
BETA: float = 100.0

#: Control gains of Sec. VI.
PAPER_GAINS: Dict[str, Dict[str, Any]] = {
    "fl": {"kp": 2.0, "delta1": 6.0, "delta2": 8.0},
    "pid": {
        "k_pd": [1.62, 8.1, 0.89, 1.18],  # [kp1, kp2, kd1, kd2]
        "k_i": [0.17, 1.75],  # [ki1, ki2]
    },
    "ot": {
        "r_star": 0.55,
        "h": 0.6,
        "k1": 6.0,
        "k2": 8.0,
        "k3": 1.0,
        "variant": "printed",
    },
}


# ---------------------------------------------------------------------------
# Model, eqs. (1)-(4)
# ---------------------------------------------------------------------------


def M(theta: ArrayLike, q: ArrayLike) -> FloatArray:
    """Inertia matrix M(q) of eq. (1).

    M = [[th1 + th2 sin^2 q2, th3 cos q2],
         [th3 cos q2,         th4       ]].
    """
    th = np.asarray(theta, dtype=float)
    q2 = float(np.asarray(q, dtype=float)[1])
    s, c = math.sin(q2), math.cos(q2)
    return np.array(
        [
            [th[0] + th[1] * s * s, th[2] * c],
            [th[2] * c, th[3]],
        ]
    )


def C(theta: ArrayLike, q: ArrayLike, dq: ArrayLike) -> FloatArray:
    """Centrifugal/Coriolis matrix C(q, dq) of eq. (1).

    C = [[ 1/2 th2 dq2 sin 2q2,  -th3 dq2 sin q2 + 1/2 th2 dq1 sin 2q2],
         [-1/2 th2 dq1 sin 2q2,   0                                  ]].
    """
    th = np.asarray(theta, dtype=float)
    q2 = float(np.asarray(q, dtype=float)[1])
    dq1, dq2 = (float(v) for v in np.asarray(dq, dtype=float))
    s, s2 = math.sin(q2), math.sin(2.0 * q2)
    return np.array(
        [
            [0.5 * th[1] * dq2 * s2, -th[2] * dq2 * s + 0.5 * th[1] * dq1 * s2],
            [-0.5 * th[1] * dq1 * s2, 0.0],
        ]
    )


def g(theta: ArrayLike, q: ArrayLike) -> FloatArray:
    """Gravity vector of eq. (1): g(q) = [0, -th5 sin q2]^T (q2 = 0 upright)."""
    th = np.asarray(theta, dtype=float)
    q2 = float(np.asarray(q, dtype=float)[1])
    return np.array([0.0, -th[4] * math.sin(q2)])


def fv(theta: ArrayLike, dq: ArrayLike) -> FloatArray:
    """Viscous friction of eq. (1): f_v = [th6 dq1, th7 dq2]^T."""
    th = np.asarray(theta, dtype=float)
    dq = np.asarray(dq, dtype=float)
    return np.array([th[5] * dq[0], th[6] * dq[1]])


def fc(theta: ArrayLike, beta: float, dq: ArrayLike) -> FloatArray:
    """Smooth Coulomb friction of eq. (1): f_c = [th8 tanh(b dq1), th9 tanh(b dq2)]^T."""
    th = np.asarray(theta, dtype=float)
    dq = np.asarray(dq, dtype=float)
    return np.array([th[7] * np.tanh(beta * dq[0]), th[8] * np.tanh(beta * dq[1])])


def fz(theta: ArrayLike, beta: float, q: ArrayLike, dq: ArrayLike) -> FloatArray:
    """Drift of the acceleration, eq. (3): f_z = M^-1 [-C dq - g - f_v - f_c]."""
    dq = np.asarray(dq, dtype=float)
    rhs = -C(theta, q, dq) @ dq - g(theta, q) - fv(theta, dq) - fc(theta, beta, dq)
    return np.linalg.solve(M(theta, q), rhs)


def gz(theta: ArrayLike, q: ArrayLike) -> FloatArray:
    """Input direction of the acceleration, eq. (4): g_z = [M22, -M12]^T / det M.

    This is the first column of M^-1, i.e. M^-1 [1, 0]^T since u = [tau, 0]^T.
    """
    m = M(theta, q)
    det = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
    return np.array([m[1, 1], -m[0, 1]]) / det


def accel(theta: ArrayLike, beta: float, q: ArrayLike, dq: ArrayLike, tau: float) -> FloatArray:
    """Joint accelerations, eq. (2): d/dt dq = f_z(q, dq) + g_z(q) tau."""
    return fz(theta, beta, q, dq) + gz(theta, q) * tau


# ---------------------------------------------------------------------------
# Controllers
# ---------------------------------------------------------------------------


def _errors(
    q: ArrayLike, dq: ArrayLike, qd1: float, dqd1: float
) -> Tuple[float, float, float, float]:
    """Error state x = [e1, e2, de1, de2] of eqs. (5)-(6), with q_d2 = 0."""
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    return qd1 - q[0], 0.0 - q[1], dqd1 - dq[0], 0.0 - dq[1]


def tau_fl(
    theta: ArrayLike,
    beta: float,
    q: ArrayLike,
    dq: ArrayLike,
    qd1: float,
    dqd1: float,
    ddqd1: float,
    kp: float,
    delta1: float,
    delta2: float,
) -> Tuple[float, float]:
    """Feedback-linearization controller, eqs. (9)-(11).  Returns (tau, y).

    y   = D1 e1 + D2 e2 + de1 + de2                                    (9)
    tau = (-D1 de1 - D2 de2 - ddqd1 + fz1 + fz2 - Kp y) / (-(gz1 + gz2)) (11)

    With this tau, eq. (10) gives dy/dt = -Kp y, eq. (12).  Singular where
    gz1 + gz2 = 0, i.e. |q2| = arccos(th4/th3), eq. (14).
    """
    e1, e2, de1, de2 = _errors(q, dq, qd1, dqd1)
    y = delta1 * e1 + delta2 * e2 + de1 + de2
    f = fz(theta, beta, q, dq)
    b = gz(theta, q)
    num = -delta1 * de1 - delta2 * de2 - ddqd1 + f[0] + f[1] - kp * y
    den = -(b[0] + b[1])
    tau = np.float64(num) / np.float64(den)
    return float(tau), float(y)


class PidRef:
    """PID controller, eqs. (49), (52), (53).

    tau = -K_PD x - K_I xi, x = [e1, e2, de1, de2], K_PD = [kp1, kp2, kd1, kd2],
    K_I = [ki1, ki2], d/dt xi = e (52).  The integral is forward Euler as
    docs/conventions.md pins: xi_k = xi_{k-1} + T e_{k-1}, xi_0 = 0.  The error of
    the previous call is held until this one: after a late tick ``dt`` (the
    time since the previous call) replaces T in that step.
    """

    def __init__(self, k_pd: ArrayLike, k_i: ArrayLike, T: float) -> None:
        self.k_pd: FloatArray = np.asarray(k_pd, dtype=float).reshape(4)
        self.k_i: FloatArray = np.asarray(k_i, dtype=float).reshape(2)
        self.T: float = float(T)
        self.xi: FloatArray = np.zeros(2)
        self.e_prev: Optional[FloatArray] = None

    def reset(self) -> None:
        """Set the integral state back to xi_0 = 0."""
        self.xi = np.zeros(2)
        self.e_prev = None

    def step(
        self, q: ArrayLike, dq: ArrayLike, qd1: float, dqd1: float, dt: Optional[float] = None
    ) -> float:
        """One control instant: return tau_k = -K_PD x_k - K_I xi_k, eq. (53)."""
        e1, e2, de1, de2 = _errors(q, dq, qd1, dqd1)
        if self.e_prev is not None:
            self.xi = self.xi + (self.T if dt is None else dt) * self.e_prev
        x = np.array([e1, e2, de1, de2])
        tau = -float(self.k_pd @ x) - float(self.k_i @ self.xi)
        self.e_prev = np.array([e1, e2])
        return tau


def ot_G(theta: ArrayLike, q2: float, r_star: float, h: float, variant: str = "printed") -> float:
    """G(q2) of eq. (56).

    printed: G = ([th1 + th2 s^2] h - th3 r*) / (th3 h c^2 - th2 r*)
    exact:   same with th4 instead of th2 in the denominator (exact output
             linearization of Z for th2 != th4; the paper assumes th2 = th4, (54)).
    """
    th = np.asarray(theta, dtype=float)
    s, c = math.sin(q2), math.cos(q2)
    if variant == "printed":
        th_den = th[1]
    elif variant == "exact":
        th_den = th[3]
    else:
        raise ValueError(f"unknown tau_ot variant {variant!r}")
    num = (th[0] + th[1] * s * s) * h - th[2] * r_star
    den = th[2] * h * c * c - th_den * r_star
    return float(np.float64(num) / np.float64(den))


def ot_N(theta: ArrayLike, q2: float, r_star: float, h: float, variant: str = "printed") -> float:
    """N(q2) of eq. (56): N = (1/r*) [(th1 + th2 s^2) - G(q2) th3 c^2]."""
    th = np.asarray(theta, dtype=float)
    s, c = math.sin(q2), math.cos(q2)
    G = ot_G(theta, q2, r_star, h, variant)
    return ((th[0] + th[1] * s * s) - G * th[2] * c * c) / r_star


def tau_ot(
    theta: ArrayLike,
    beta: float,
    q: ArrayLike,
    dq: ArrayLike,
    qd1: float,
    dqd1: float,
    ddqd1: float,
    r_star: float,
    h: float,
    k1: float,
    k2: float,
    k3: float,
    variant: str = "printed",
) -> float:
    """Output-tracking controller with friction compensation, eqs. (55)-(56).

    Z = r* q1 + h sin q2 (55), dZ = r* dq1 + h cos(q2) dq2, and, as docs/conventions.md
    pins (Z_d = r* sin(wt), eqs. (58)-(59)), Z_d = r* qd1, dZ_d = r* dqd1,
    ddZ_d = r* ddqd1.  Eq. (56), term by term as printed:

      tau = th2 G s c^2 dq1^2 + th5 G s c
            - G c th7 dq2 - G c th9 tanh(b dq2)
            + th6 dq1 + th8 tanh(b dq1) + [N h - th3] s dq2^2
            + th2 sin(2 q2) dq1 dq2 - K1 N dZ
            - K2 N Z + N v,
      v   = ddZ_d + K1 dZ_d + K2 Z_d - K3 dq2.

    ``variant`` selects G(q2), see :func:`ot_G`.
    """
    th = np.asarray(theta, dtype=float)
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    q1, q2 = float(q[0]), float(q[1])
    dq1, dq2 = float(dq[0]), float(dq[1])
    s, c = math.sin(q2), math.cos(q2)

    G = ot_G(th, q2, r_star, h, variant)
    N = ot_N(th, q2, r_star, h, variant)

    Z = r_star * q1 + h * s
    dZ = r_star * dq1 + h * c * dq2
    Zd = r_star * qd1
    dZd = r_star * dqd1
    ddZd = r_star * ddqd1
    v = ddZd + k1 * dZd + k2 * Zd - k3 * dq2

    tau = (
        th[1] * G * s * c**2 * dq1**2
        + th[4] * G * s * c
        - G * c * th[6] * dq2
        - G * c * th[8] * math.tanh(beta * dq2)
        + th[5] * dq1
        + th[7] * math.tanh(beta * dq1)
        + (N * h - th[2]) * s * dq2**2
        + th[1] * math.sin(2.0 * q2) * dq1 * dq2
        - k1 * N * dZ
        - k2 * N * Z
        + N * v
    )
    return float(tau)


# ---------------------------------------------------------------------------
# Velocity estimate, eq. (60)
# ---------------------------------------------------------------------------


class DiffRef:
    """Backward ("dirty") difference of eq. (60): dq_k = (q_k - q_{k-1}) / T.

    q_{-1} := q_0 (docs/conventions.md), so the first output is 0.
    """

    def __init__(self, T: float) -> None:
        self.T: float = float(T)
        self._q_prev: Optional[FloatArray] = None

    def reset(self) -> None:
        """Forget the previous sample (next step() returns 0 again)."""
        self._q_prev = None

    def step(self, q_m: ArrayLike) -> FloatArray:
        """Feed the measurement q_m,k; return the velocity estimate at t_k."""
        q = np.array(q_m, dtype=float)
        prev = q if self._q_prev is None else self._q_prev
        dq = (q - prev) / self.T
        self._q_prev = q
        return dq


class FilteredDiffRef:
    """First-order low-pass of the backward difference of eq. (60).

    dq_k = a dq_{k-1} + (1 - a) (q_k - q_{k-1}) / T, a = exp(-2 pi f_c T),
    dq_{-1} = 0, q_{-1} := q_0.  An option; the paper configurations use
    :class:`DiffRef` (docs/conventions.md).
    """

    def __init__(self, T: float, cutoff_hz: float) -> None:
        self.T: float = float(T)
        self.cutoff_hz: float = float(cutoff_hz)
        self.a: float = math.exp(-2.0 * math.pi * self.cutoff_hz * self.T)
        self._q_prev: Optional[FloatArray] = None
        self._dq_prev: FloatArray = np.zeros(2)

    def reset(self) -> None:
        """Back to dq_{-1} = 0 and no previous sample."""
        self._q_prev = None
        self._dq_prev = np.zeros(2)

    def step(self, q_m: ArrayLike) -> FloatArray:
        """Feed the measurement q_m,k; return the filtered velocity estimate."""
        q = np.array(q_m, dtype=float)
        prev = q if self._q_prev is None else self._q_prev
        raw = (q - prev) / self.T
        dq = self.a * self._dq_prev + (1.0 - self.a) * raw
        self._q_prev = q
        self._dq_prev = dq
        return dq


# ---------------------------------------------------------------------------
# Reference, eq. (57)
# ---------------------------------------------------------------------------


def sine_ref(t: ArrayLike, amplitude: float = 1.0, omega: float = 1.0) -> Tuple[Any, Any, Any]:
    """Desired arm trajectory, eq. (57) with amplitude A.

    Returns (qd1, dqd1, ddqd1) = (A sin wt, A w cos wt, -A w^2 sin wt).
    Works on floats and arrays.
    """
    s = np.sin(omega * np.asarray(t, dtype=float))
    c = np.cos(omega * np.asarray(t, dtype=float))
    qd1 = amplitude * s
    dqd1 = amplitude * omega * c
    ddqd1 = -amplitude * omega**2 * s
    if np.ndim(qd1) == 0:
        return float(qd1), float(dqd1), float(ddqd1)
    return qd1, dqd1, ddqd1


# ---------------------------------------------------------------------------
# Plant: encoder and integration
# ---------------------------------------------------------------------------


def quantize(q: ArrayLike, counts_per_rev: int) -> Any:
    """Encoder measurement: Delta * round(q / Delta), Delta = 2 pi / counts_per_rev.

    Rounds to the nearest count with floor(x + 1/2) (ties go up).  Identity
    when counts_per_rev == 0 (ideal sensor).
    """
    q = np.asarray(q, dtype=float)
    if counts_per_rev == 0:
        return q.copy()
    delta = 2.0 * math.pi / counts_per_rev
    return delta * np.floor(q / delta + 0.5)


def _state_derivative(
    th: Tuple[float, ...], beta: float, x: Tuple[float, float, float, float], tau: float
) -> Tuple[float, float, float, float]:
    """dx/dt for x = [q1, q2, dq1, dq2] with plain floats (RK4 inner loop).

    Same model as :func:`accel` (eqs. (1)-(4)), expanded so the integrator
    does not allocate arrays; the 2x2 system M ddq = u - C dq - g - fv - fc
    is solved by Cramer's rule.
    """
    th1, th2, th3, th4, th5, th6, th7, th8, th9 = th
    _, q2, dq1, dq2 = x
    s = math.sin(q2)
    c = math.cos(q2)
    s2 = 2.0 * s * c  # sin(2 q2)
    m11 = th1 + th2 * s * s
    m12 = th3 * c
    m22 = th4
    # C(q, dq) dq, eq. (1)
    cdq1 = 0.5 * th2 * dq2 * s2 * dq1 + (-th3 * dq2 * s + 0.5 * th2 * dq1 * s2) * dq2
    cdq2 = -0.5 * th2 * dq1 * s2 * dq1
    r1 = tau - cdq1 - th6 * dq1 - th8 * math.tanh(beta * dq1)
    r2 = -cdq2 + th5 * s - th7 * dq2 - th9 * math.tanh(beta * dq2)
    det = m11 * m22 - m12 * m12
    ddq1 = (m22 * r1 - m12 * r2) / det
    ddq2 = (m11 * r2 - m12 * r1) / det
    return dq1, dq2, ddq1, ddq2


def rk4_step(
    theta: ArrayLike,
    beta: float,
    x: ArrayLike,
    tau: float,
    T: float,
    substeps: int = 10,
) -> FloatArray:
    """Advance x = [q1, q2, dq1, dq2] over one period T with tau held (ZOH).

    Classical 4th-order Runge-Kutta on dx/dt = [dq, f_z + g_z tau] (eq. (2)),
    with ``substeps`` equal substeps of T/substeps.  A state that overflows
    is returned as NaN.
    """
    th = tuple(float(v) for v in np.asarray(theta, dtype=float))
    tau = float(tau)
    h = float(T) / int(substeps)
    y = tuple(float(v) for v in np.asarray(x, dtype=float))
    f = _state_derivative
    try:
        for _ in range(int(substeps)):
            k1 = f(th, beta, y, tau)
            k2 = f(th, beta, tuple(y[i] + 0.5 * h * k1[i] for i in range(4)), tau)
            k3 = f(th, beta, tuple(y[i] + 0.5 * h * k2[i] for i in range(4)), tau)
            k4 = f(th, beta, tuple(y[i] + h * k3[i] for i in range(4)), tau)
            y = tuple(
                y[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(4)
            )
    except (ValueError, OverflowError, ZeroDivisionError):
        return np.full(4, np.nan)
    return np.array(y)


# ---------------------------------------------------------------------------
# Closed loop
# ---------------------------------------------------------------------------


def run_closed_loop(
    controller: str,
    *,
    theta: ArrayLike = THETA_PAPER,
    beta: float = BETA,
    T: float = 1e-3,
    duration: float = 15.0,
    amplitude: float = 1.0,
    omega: float = 1.0,
    counts_per_rev: int = 4000,
    substeps: int = 10,
    tau_max: float = math.inf,
    gains: Optional[Mapping[str, Any]] = None,
    velocity: str = "difference",
    cutoff_hz: Optional[float] = None,
    x0: Optional[ArrayLike] = None,
    estimator: Optional[Any] = None,
) -> Dict[str, FloatArray]:
    """Sampled-data closed loop of the plant (1) and one controller.

    controller: "fl" (eq. (11)), "pid" (eq. (53)) or "ot" (eq. (56)).
    gains: by the argument names of :func:`tau_fl` / :class:`PidRef` /
    :func:`tau_ot`; missing entries are taken from :data:`PAPER_GAINS`.
    velocity: "difference" (eq. (60), :class:`DiffRef`) or "filtered"
    (:class:`FilteredDiffRef`, needs ``cutoff_hz``).
    x0: initial true state [q1, q2, dq1, dq2], zero by default.
    estimator: instead of ``velocity``, an object whose ``step(q_m, tau_prev)``
    returns (dq_est, the position the controller uses), tau_prev the torque
    applied over the last period (npref_kalman's Kalman references).

    At t_k = k*T, k = 0..N, N = round(duration/T): measure
    q_m = quantize(q(t_k)), estimate dq from q_m, evaluate the reference
    (57), compute tau, saturate to [-tau_max, tau_max], record, then hold tau
    over [t_k, t_k+1) and integrate with :func:`rk4_step`.

    Returns arrays of length N+1: t, q1, q2 (true), q1_m, q2_m (measured),
    dq1_est, dq2_est, qd1, dqd1, ddqd1, tau (saturated, applied), y (output
    (9) for "fl", NaN otherwise).
    """
    if controller not in PAPER_GAINS:
        raise ValueError(f"unknown controller {controller!r}")
    gn: Dict[str, Any] = {**PAPER_GAINS[controller], **dict(gains or {})}
    th = np.asarray(theta, dtype=float)
    T = float(T)
    N = int(round(duration / T))

    if velocity == "difference":
        vel: Any = DiffRef(T)
    elif velocity == "filtered":
        if cutoff_hz is None:
            raise ValueError("velocity='filtered' needs cutoff_hz")
        vel = FilteredDiffRef(T, cutoff_hz)
    else:
        raise ValueError(f"unknown velocity estimate {velocity!r}")

    pid = PidRef(gn["k_pd"], gn["k_i"], T) if controller == "pid" else None

    keys = (
        "t",
        "q1",
        "q2",
        "q1_m",
        "q2_m",
        "dq1_est",
        "dq2_est",
        "qd1",
        "dqd1",
        "ddqd1",
        "tau",
        "y",
    )
    rec = {k: np.full(N + 1, np.nan) for k in keys}

    x = np.zeros(4) if x0 is None else np.array(x0, dtype=float).reshape(4)
    tau_prev = 0.0
    for k in range(N + 1):
        t = k * T
        q_true = x[:2]
        q_m = quantize(q_true, counts_per_rev)
        if estimator is None:
            dq_est, q_c = vel.step(q_m), q_m
        else:
            dq_est, q_c = estimator.step(q_m, tau_prev)
        qd1, dqd1, ddqd1 = sine_ref(t, amplitude, omega)

        y = math.nan
        if controller == "fl":
            tau, y = tau_fl(
                th, beta, q_c, dq_est, qd1, dqd1, ddqd1, gn["kp"], gn["delta1"], gn["delta2"]
            )
        elif controller == "pid":
            assert pid is not None
            tau = pid.step(q_c, dq_est, qd1, dqd1)
        else:
            tau = tau_ot(
                th,
                beta,
                q_c,
                dq_est,
                qd1,
                dqd1,
                ddqd1,
                gn["r_star"],
                gn["h"],
                gn["k1"],
                gn["k2"],
                gn["k3"],
                gn.get("variant", "printed"),
            )
        tau = min(max(tau, -tau_max), tau_max)  # NaN passes through

        rec["t"][k] = t
        rec["q1"][k] = x[0]
        rec["q2"][k] = x[1]
        rec["q1_m"][k] = q_m[0]
        rec["q2_m"][k] = q_m[1]
        rec["dq1_est"][k] = dq_est[0]
        rec["dq2_est"][k] = dq_est[1]
        rec["qd1"][k] = qd1
        rec["dqd1"][k] = dqd1
        rec["ddqd1"][k] = ddqd1
        rec["tau"][k] = tau
        rec["y"][k] = y
        tau_prev = tau

        if k < N:
            x = rk4_step(th, beta, x, tau, T, substeps)
    return rec


# ---------------------------------------------------------------------------
# Performance indexes, Tables II and III
# ---------------------------------------------------------------------------


def cumtrapz(t: ArrayLike, f: ArrayLike) -> FloatArray:
    """Cumulative trapezoid, starting at 0 at t[0]: F_j = sum_{i<j} (t_{i+1}-t_i)(f_i+f_{i+1})/2."""
    t = np.asarray(t, dtype=float)
    f = np.asarray(f, dtype=float)
    out = np.zeros(t.shape)
    if t.size > 1:
        out[1:] = np.cumsum(0.5 * (t[1:] - t[:-1]) * (f[1:] + f[:-1]))
    return out


def metrics(
    t: ArrayLike,
    e1: ArrayLike,
    e2: ArrayLike,
    tau: ArrayLike,
    t1: float,
    t2: float,
) -> Dict[str, Any]:
    """Indexes of Sec. VI-C over t1 <= t <= t2 (both ends, 1e-9 tolerance).

    MAV{e}   = 1/(t2-t1) int (|e1| + |e2|)              (Table II)
    RMS{e}   = sqrt(1/(t2-t1) int (e1^2 + e2^2))
    RMS{tau} = sqrt(1/(t2-t1) int tau^2)
    IAE(t) = int_t1^t (|e1| + |e2|), ISE(t) = int_t1^t (e1^2 + e2^2)  (Table III)
    Integrals by the trapezoidal rule over the samples; iae/ise are the final
    values IAE(t2), ISE(t2); iae_fit/ise_fit are (m, b) of the least-squares
    line l = m t + b of IAE(t)/ISE(t) against absolute t (np.polyfit, deg 1).
    """
    t = np.asarray(t, dtype=float)
    e1 = np.asarray(e1, dtype=float)
    e2 = np.asarray(e2, dtype=float)
    tau = np.asarray(tau, dtype=float)
    sel = (t >= t1 - 1e-9) & (t <= t2 + 1e-9)
    tw = t[sel]
    abs_e = np.abs(e1[sel]) + np.abs(e2[sel])
    sq_e = e1[sel] ** 2 + e2[sel] ** 2
    sq_tau = tau[sel] ** 2

    span = t2 - t1
    iae_t = cumtrapz(tw, abs_e)
    ise_t = cumtrapz(tw, sq_e)
    int_tau2 = cumtrapz(tw, sq_tau)[-1]
    m_iae, b_iae = np.polyfit(tw, iae_t, 1)
    m_ise, b_ise = np.polyfit(tw, ise_t, 1)
    return {
        "mav_e": float(iae_t[-1] / span),
        "rms_e": float(math.sqrt(ise_t[-1] / span)),
        "rms_tau": float(math.sqrt(int_tau2 / span)),
        "iae": float(iae_t[-1]),
        "ise": float(ise_t[-1]),
        "iae_fit": (float(m_iae), float(b_iae)),
        "ise_fit": (float(m_ise), float(b_ise)),
    }


def closed_loop_metrics(rec: Mapping[str, FloatArray], t1: float, t2: float) -> Dict[str, Any]:
    """:func:`metrics` of a :func:`run_closed_loop` record.

    In simulation e is taken from the true positions at the sample instants
    (docs/conventions.md): e1 = qd1 - q1, e2 = -q2.
    """
    return metrics(rec["t"], rec["qd1"] - rec["q1"], -rec["q2"], rec["tau"], t1, t2)
