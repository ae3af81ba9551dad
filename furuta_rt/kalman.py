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
iterating the Riccati recursion to convergence (numpy only; no scipy at run
time).

With ``velocity.kalman.model: plant`` the state is [q, q̇] alone: the
acceleration of the prediction is f_z + g_z τ of the controller's model
(eqs. 2-4), and ``plant_process_noise`` (rad²/s³) is the density of the
white acceleration that model misses.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Sequence, Tuple

import numpy as np

Config = Dict[str, Any]

#: the finest resolution a configured encoder can have (2^24 counts/rev, the
#: schema's bound), used for exact encoders (counts_per_rev 0): the filter
#: needs some R, and this one makes it follow the measurement closely.
EXACT_DELTA_RAD = 2.0 * math.pi / float(1 << 24)
MAX_ITERATIONS = 1_000_000


class KalmanError(ValueError):
    """The Riccati recursion did not converge (a process noise far outside
    any sensible range)."""


def transition(T: float, order: int = 3) -> np.ndarray:
    """F over one period: [[1, T, T²/2], [0, 1, T], [0, 0, 1]] (order 3, the
    constant-acceleration model) or [[1, T], [0, 1]] (order 2, the plant model,
    whose acceleration is an input)."""
    F = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    return F[:order, :order].copy()


def process_covariance(T: float, q: float, order: int = 3) -> np.ndarray:
    """Q over one period T: of white jerk with spectral density q (rad²/s⁵)
    for order 3; of white acceleration (the plant model's error, rad²/s³)
    for order 2."""
    if order == 2:
        return q * np.array([[T**3 / 3.0, T**2 / 2.0], [T**2 / 2.0, T]])
    return q * np.array([[T**5 / 20.0, T**4 / 8.0, T**3 / 6.0],
                         [T**4 / 8.0, T**3 / 3.0, T**2 / 2.0],
                         [T**3 / 6.0, T**2 / 2.0, T]])


def measurement_variance(delta_rad: float) -> float:
    """R = Δ²/12, the variance of the rounding error of an encoder of
    resolution Δ (rad); Δ = 0 (exact encoders) uses :data:`EXACT_DELTA_RAD`."""
    d = delta_rad if delta_rad > 0.0 else EXACT_DELTA_RAD
    return d * d / 12.0


def steady_state_gain(T: float, q: float, R: float,
                      order: int = 3) -> Tuple[List[float], np.ndarray]:
    """(K, P): the steady-state Kalman gain [K_q, K_dq, K_ddq] (K_ddq = 0 for
    order 2) and the predicted covariance P of the discrete Riccati equation,
    by iterating P <- F (P - P Hᵀ (H P Hᵀ + R)⁻¹ H P) Fᵀ + Q until P stops
    changing (relative 1e-14 in every element)."""
    if not (T > 0 and math.isfinite(T) and q > 0 and math.isfinite(q) and R > 0
            and math.isfinite(R)) or order not in (2, 3):
        raise ValueError(f"steady_state_gain needs T, q, R > 0 and finite; got {T}, {q}, {R}")
    F = transition(T, order)
    Q = process_covariance(T, q, order)
    P = Q.copy() + np.diag([R, R / T**2, R / T**4][:order])
    for _ in range(MAX_ITERATIONS):
        S = P[0, 0] + R
        Pu = P - np.outer(P[:, 0], P[0, :]) / S  # the updated covariance
        Pn = F @ Pu @ F.T + Q
        Pn = 0.5 * (Pn + Pn.T)
        if np.all(np.abs(Pn - P) <= 1e-14 * np.abs(Pn)):
            P = Pn
            break
        P = Pn
    else:
        raise KalmanError(f"the Riccati recursion did not converge for q = {q:g}, R = {R:g}")
    K = [float(k) for k in P[:, 0] / (P[0, 0] + R)]
    return K + [0.0] * (3 - order), P


def resolution_rad(cfg: Config) -> List[float]:
    """Δ per joint [arm, pendulum] (rad) of the configured backend's encoders;
    0 for exact encoders."""
    if cfg["backend"]["kind"] == "s626":
        cpr = cfg["backend"]["s626"]["counts_per_rev"]
        if cpr is None:  # not calibrated yet: validate refuses to start then
            return [0.0, 0.0]
        return [2.0 * math.pi / float(c) for c in cpr]
    c = int(cfg["plant"]["counts_per_rev"])
    return [2.0 * math.pi / c if c > 0 else 0.0] * 2


def gains(cfg: Config) -> List[List[float]]:
    """K per joint [arm, pendulum] for a validated config."""
    T = float(cfg["loop"]["period_s"])
    k = cfg["velocity"]["kalman"]
    plant = k["model"] == "plant"
    qn: Sequence[float] = k["plant_process_noise"] if plant else k["process_noise"]
    return [steady_state_gain(T, float(qn[j]), measurement_variance(d), 2 if plant else 3)[0]
            for j, d in enumerate(resolution_rad(cfg))]
