"""Independent numpy reference of the Kalman velocity estimate
(``velocity.method: kalman``), written apart from the package: its own
steady-state gain (the Riccati recursion run to convergence, not the
package's doubling algorithm), its own filter step, and a closed loop of
the plant (npref) with it.

Model per joint (docs/velocity.md):

* ``acceleration``: x = [q, dq, ddq], x_{k+1} = F(T) x_k + w, white jerk of
  spectral density q: Q = q [[T^5/20, T^4/8, T^3/6], [T^4/8, T^3/3, T^2/2],
  [T^3/6, T^2/2, T]];
* ``plant``: x = [q, dq], the acceleration of the prediction is
  u = f_z + g_z tau (npref.fz, npref.gz) at the last estimate and the torque
  held since the last sample; white acceleration of density q:
  Q = q [[T^3/3, T^2/2], [T^2/2, T]]; the gain is designed on the
  prediction linearised about the upright at rest, F = [[1 + T^2/2 a, T],
  [T a, 1]], a = d(ddq_j)/dq_j (the pendulum's gravity; 0 for the arm);

measured q_m = q + v, R = Delta^2/12.  A sample n periods after the last is
predicted with F(nT) (the acceleration held) and corrected once with the
steady-state gain.  The innovation is wrapped into (-pi, pi].
"""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from oracle import npref

FloatArray = np.ndarray

#: R for exact encoders: the resolution of a 2^24-count encoder (the
#: package's documented choice; an exact encoder has no quantisation).
EXACT_DELTA = 2.0 * math.pi / 2**24


def f_matrix(h: float, order: int, a: float = 0.0) -> FloatArray:
    """The transition of the gain's design.  Order 2 (the plant model): the
    Jacobian of the prediction q + h v + h^2/2 u(q), v + h u(q) with
    du/dq = a."""
    if order == 2:
        return np.array([[1.0 + h * h / 2.0 * a, h], [h * a, 1.0]])
    return np.array([[1.0, h, h * h / 2.0], [0.0, 1.0, h], [0.0, 0.0, 1.0]])


def stiffness(theta: Any = tuple(npref.THETA_PAPER)) -> FloatArray:
    """d(ddq_j)/dq_j at the upright at rest: M(0) ddq = -dg/dq q, g from
    eq. (1) (g2 = -theta5 sin q2), so ddq = M(0)^-1 [0, theta5 q2]."""
    th = np.asarray(theta, dtype=float)
    col = np.linalg.solve(npref.M(th, [0.0, 0.0]), np.array([0.0, th[4]]))
    return np.array([0.0, col[1]])


def q_matrix(h: float, q: float, order: int) -> FloatArray:
    if order == 3:
        m = [
            [h**5 / 20, h**4 / 8, h**3 / 6],
            [h**4 / 8, h**3 / 3, h**2 / 2],
            [h**3 / 6, h**2 / 2, h],
        ]
    else:
        m = [[h**3 / 3, h**2 / 2], [h**2 / 2, h]]
    return q * np.array(m)


def r_of(counts_per_rev: float) -> float:
    d = 2.0 * math.pi / counts_per_rev if counts_per_rev else EXACT_DELTA
    return d * d / 12.0


def dare_recursion(F: FloatArray, Q: FloatArray, R: float, max_iter: int = 2_000_000) -> FloatArray:
    """The predicted covariance P of the steady state: the Riccati recursion
    P <- F (P - P Hᵀ (H P Hᵀ + R)⁻¹ H P) Fᵀ + Q, H = [1, 0, ...], iterated from
    P = Q until it stops changing (the filter's own covariance run to its
    end; the package uses the doubling algorithm instead)."""
    P = Q.copy()
    for _ in range(max_iter):
        Pu = P - np.outer(P[:, 0], P[0, :]) / (P[0, 0] + R)
        Pn = F @ Pu @ F.T + Q
        Pn = 0.5 * (Pn + Pn.T)
        if np.all(np.abs(Pn - P) <= 1e-15 * np.abs(Pn)):
            return Pn
        P = Pn
    raise RuntimeError("the Riccati recursion did not converge")


def dare_residual(F: FloatArray, Q: FloatArray, R: float, P: FloatArray) -> float:
    """max |rhs - P| / max |P| of the filter Riccati equation."""
    PH = P[:, :1]
    rhs = F @ (P - PH @ PH.T / (P[0, 0] + R)) @ F.T + Q
    return float(np.max(np.abs(rhs - P)) / np.max(np.abs(P)))


def gain(T: float, q: float, counts_per_rev: float, order: int = 3, a: float = 0.0) -> FloatArray:
    """The steady-state gain [K_q, K_dq, K_ddq] (K_ddq = 0 for order 2, whose
    design has the plant's stiffness a, see :func:`stiffness`)."""
    F = f_matrix(T, order, a)
    Q = q_matrix(T, q, order)
    R = r_of(counts_per_rev)
    P = dare_recursion(F, Q, R)
    assert dare_residual(F, Q, R, P) < 1e-10
    K = P[:, 0] / (P[0, 0] + R)
    return np.concatenate([K, np.zeros(3 - order)])


def wrap(d: float) -> float:
    if d > math.pi or d <= -math.pi:
        d -= 2.0 * math.pi * math.floor((d + math.pi) / (2.0 * math.pi))
    return d


class KalmanRef:
    """The estimator of both joints.  step(q_m, periods, tau) -> (dq, q_f):
    tau is the torque held since the previous sample (the plant model)."""

    def __init__(
        self,
        T: float,
        K: Any,
        model: str = "acceleration",
        theta: Any = tuple(npref.THETA_PAPER),
        beta: float = npref.BETA,
    ) -> None:
        self.T = float(T)
        self.K = np.array(K, dtype=float).reshape(2, 3)
        self.model = model
        self.theta = np.array(theta, dtype=float)
        self.beta = float(beta)
        self.x: Optional[FloatArray] = None  # rows: joints; q, dq, ddq

    def step(
        self,
        q_m: Sequence[float],
        periods: int = 1,
        tau: float = 0.0,
        u: Optional[Sequence[float]] = None,
    ) -> Tuple[FloatArray, FloatArray]:
        """u: the plant model's acceleration for this prediction instead of
        f_z + g_z tau (the first step after switching to the plant model
        at run time predicts with none)."""
        z = np.array(q_m, dtype=float)
        if self.x is None:  # the first sample: at rest there, nothing predicted
            self.x = np.zeros((2, 3))
            self.x[:, 0] = z
            return self.x[:, 1].copy(), self.x[:, 0].copy()
        h = self.T * max(1, int(periods))
        if self.model == "plant" and u is not None:
            acc = np.array(u, dtype=float)
        elif self.model == "plant":
            qe, ve = self.x[:, 0], self.x[:, 1]
            t = tau if math.isfinite(tau) else 0.0
            acc = npref.fz(self.theta, self.beta, qe, ve) + npref.gz(self.theta, qe) * t
        else:
            acc = self.x[:, 2]
        for j in range(2):
            q, v, a = self.x[j]
            a = float(acc[j])
            qp = q + h * v + h * h / 2.0 * a
            vp = v + h * a
            d = z[j] - qp
            w = wrap(d)
            qp += w - d if w != d else 0.0
            r = w
            self.x[j] = [qp + self.K[j, 0] * r, vp + self.K[j, 1] * r, a + self.K[j, 2] * r]
        return self.x[:, 1].copy(), self.x[:, 0].copy()


def replay(
    rec: Any,
    T: float,
    K: Sequence[Sequence[float]],
    model: str = "acceleration",
    samples_at_write: bool = False,
) -> Tuple[FloatArray, FloatArray]:
    """(dq, q_f), one row per record: the records' measured positions through
    KalmanRef, the periods from the tick indexes, the torque held since the
    previous sample from the records (the one before it when the positions
    were read with the write)."""
    n = len(rec)
    est = KalmanRef(T, K, model)
    dq = np.zeros((n, 2))
    qf = np.zeros((n, 2))
    tick = np.asarray(rec["tick"], dtype=np.int64)
    tau = np.asarray(rec["tau"], dtype=float)
    sample = np.concatenate([[tick[0]], tick[:-1]]) if samples_at_write else tick
    for k in range(n):
        periods = int(sample[k] - sample[k - 1]) if k and sample[k] > sample[k - 1] else 1
        lag = 2 if samples_at_write else 1
        t_held = float(tau[k - lag]) if k >= lag else 0.0
        dq[k], qf[k] = est.step([rec["q1_m"][k], rec["q2_m"][k]], periods, t_held)
    return dq, qf


def run_closed_loop_kalman(
    controller: str,
    *,
    omega: float,
    counts_per_rev: int,
    q: Tuple[float, float],
    model: str = "plant",
    position: str = "measured",
    T: float = 1e-3,
    duration: float = 15.0,
    substeps: int = 10,
    tau_max: float = 10.0,
) -> Dict[str, FloatArray]:
    """npref.run_closed_loop with the Kalman estimate instead of eq. (60);
    the same records (t, q1, q2, q1_m, q2_m, dq1_est, dq2_est, qd1, dqd1,
    ddqd1, tau, y)."""
    th = np.asarray(npref.THETA_PAPER, dtype=float)
    beta = npref.BETA
    order = 2 if model == "plant" else 3
    a = stiffness(th) if model == "plant" else np.zeros(2)
    K = [gain(T, q[j], counts_per_rev, order, a[j]) for j in range(2)]
    est = KalmanRef(T, K, model, th, beta)

    class Estimate:
        """npref.run_closed_loop's estimator: the Kalman estimate, and the
        measured or the filtered position for the controller."""

        def step(self, q_m: Any, tau_prev: float) -> Tuple[Any, Any]:
            dq_est, q_f = est.step(q_m, 1, tau_prev)
            return dq_est, q_f if position == "filtered" else q_m

    return npref.run_closed_loop(
        controller,
        theta=th,
        beta=beta,
        T=T,
        duration=duration,
        amplitude=1.0,
        omega=omega,
        counts_per_rev=counts_per_rev,
        substeps=substeps,
        tau_max=tau_max,
        estimator=Estimate(),
    )
