"""The steady-state gain of the Kalman velocity estimate (``velocity.method:
kalman``), computed at configuration time; the C core's tick only applies it
(``csrc/kalman.c``).

Per joint, the constant-acceleration model x = [q, q̇, q̈] driven by white
jerk of spectral density ``q`` (rad²/s⁵), sampled at the loop period T:

    x_{k+1} = F x_k + w_k,  F = [[1, T, T²/2], [0, 1, T], [0, 0, 1]],
    Q = E[w wᵀ] = q [[T⁵/20, T⁴/8, T³/6], [T⁴/8, T³/3, T²/2], [T³/6, T²/2, T]],
    q_m,k = q_k + v_k,  R = E[v²] = Δ²/12 (the encoder's quantisation),

with Δ = 2π / counts per revolution of the backend that is configured
(``plant.counts_per_rev`` for the sim plant, ``backend.s626.counts_per_rev``
for the Sensoray 626).  The gain is K = P Hᵀ / (H P Hᵀ + R), P the
predicted covariance of the discrete algebraic Riccati equation, found by
the doubling algorithm (numpy only; no scipy at run time): about a
millisecond, so that a runtime `set` of the noise does not hold up the
supervisor.

With ``velocity.kalman.model: plant`` the state is [q, q̇] alone: the
acceleration of the prediction is f_z + g_z τ of the controller's model
(eqs. 2-4), and ``plant_process_noise`` (rad²/s³) is the density of the
white acceleration that model misses.
"""

from __future__ import annotations

import math
from typing import List, Sequence, Tuple

import numpy as np

from furuta_rt import config
from furuta_rt.config.types import Config
from furuta_rt.controllers import riccati
from furuta_rt.hw import backends

#: the finest resolution a configured encoder can have (2^24 counts/rev, the
#: schema's bound), used for exact encoders (counts_per_rev 0): the filter
#: needs some R, and this one makes it follow the measurement closely.
EXACT_DELTA_RAD = 2.0 * math.pi / float(1 << 24)


class KalmanError(ValueError):
    """The Riccati equation did not converge (a process noise far outside
    any sensible range)."""


def transition(T: float, order: int = 3, stiffness: float = 0.0) -> np.ndarray:
    """F over one period: [[1, T, T²/2], [0, 1, T], [0, 0, 1]] (order 3, the
    constant-acceleration model), or for order 2, the plant model, the
    linearisation of its prediction q⁻ = q + T q̇ + T²/2 u, q̇⁻ = q̇ + T u with
    ∂u/∂q = stiffness: [[1 + T²/2 a, T], [T a, 1]]."""
    if order == 2:
        a = float(stiffness)
        return np.array([[1.0 + 0.5 * T * T * a, T], [T * a, 1.0]])
    return np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])


def plant_stiffness(cfg: Config) -> List[float]:
    """∂u_j/∂q_j of the plant model's acceleration u = f_z + g_z τ at the
    upright at rest, per joint (1/s²): 0 for the arm (nothing in the model
    depends on q1), θ1 θ5 / (θ1 θ4 - θ3²) for the pendulum (gravity, eqs.
    (1)-(4)).  The gain of the plant model is designed with it, so that the
    filter's error dynamics are stable about the unstable upright however
    little process noise is configured."""
    th = config.model_theta(cfg)
    return [0.0, th[0] * th[4] / (th[0] * th[3] - th[2] ** 2)]


def process_covariance(T: float, q: float, order: int = 3) -> np.ndarray:
    """Q over one period T: of white jerk with spectral density q (rad²/s⁵)
    for order 3; of white acceleration (the plant model's error, rad²/s³)
    for order 2."""
    if order == 2:
        return q * np.array([[T**3 / 3.0, T**2 / 2.0], [T**2 / 2.0, T]])
    return q * np.array(
        [
            [T**5 / 20.0, T**4 / 8.0, T**3 / 6.0],
            [T**4 / 8.0, T**3 / 3.0, T**2 / 2.0],
            [T**3 / 6.0, T**2 / 2.0, T],
        ]
    )


def measurement_variance(delta_rad: float) -> float:
    """R = Δ²/12, the variance of the rounding error of an encoder of
    resolution Δ (rad); Δ = 0 (exact encoders) uses :data:`EXACT_DELTA_RAD`."""
    d = delta_rad if delta_rad > 0.0 else EXACT_DELTA_RAD
    return d * d / 12.0


def steady_state_gain(
    T: float, q: float, R: float, order: int = 3, stiffness: float = 0.0
) -> Tuple[List[float], np.ndarray]:
    """(K, P): the steady-state Kalman gain [K_q, K_dq, K_ddq] (K_ddq = 0 for
    order 2) and the predicted covariance P of the discrete Riccati equation
    P = F P Fᵀ - F P Hᵀ (H P Hᵀ + R)⁻¹ H P Fᵀ + Q, H = [1, 0, ...].

    By the doubling algorithm: P_{2k} from P_k, so that it converges in a few
    tens of steps where the plain recursion P <- F (P - ...) Fᵀ + Q needs as
    many as its slowest pole takes (10⁵ steps and seconds for a slow filter:
    too long for a `set` on a running daemon, whose supervisor must keep
    feeding the heartbeat).  In the form X = Aᵀ X (I + G X)⁻¹ A + Q of
    `controllers.riccati.doubling`, A = Fᵀ and G = Hᵀ R⁻¹ H."""
    if not (
        T > 0 and math.isfinite(T) and q > 0 and math.isfinite(q) and R > 0 and math.isfinite(R)
    ) or order not in (2, 3):
        raise ValueError(f"steady_state_gain needs T, q, R > 0 and finite; got {T}, {q}, {R}")
    G = np.zeros((order, order))
    G[0, 0] = 1.0 / R
    P = riccati.doubling(transition(T, order, stiffness).T, G, process_covariance(T, q, order))
    if P is not None:
        K = [float(k) for k in P[:, 0] / (P[0, 0] + R)]
        return K + [0.0] * (3 - order), P
    raise KalmanError(f"the Riccati equation did not converge for q = {q:g}, R = {R:g}")


def resolution_rad(cfg: Config) -> List[float]:
    """Δ per joint [arm, pendulum] (rad) of the configured backend's encoders;
    0 for exact encoders.  The backend says (its unit's resolution_rad): a new
    backend never gets gains designed for another one's encoders."""
    return backends.resolution_rad(cfg)


def gains(cfg: Config) -> List[List[float]]:
    """K per joint [arm, pendulum] for a validated config."""
    T = float(cfg.loop.period_s)
    k = cfg.velocity.kalman
    plant = k.model == "plant"
    qn: Sequence[float] = k.plant_process_noise if plant else k.process_noise
    a = plant_stiffness(cfg) if plant else [0.0, 0.0]
    return [
        steady_state_gain(T, float(qn[j]), measurement_variance(d), 2 if plant else 3, a[j])[0]
        for j, d in enumerate(resolution_rad(cfg))
    ]
