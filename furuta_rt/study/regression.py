"""Filtered regression for identification: a zero-phase low-pass, the
regression filter lambda/(s + lambda), least squares with standard errors
(Newey-West, the residuals of 1 kHz samples are correlated), the validation
error and physical consistency.  numpy only; the regressor of the model's
rows is built by :mod:`furuta_rt.study.identify`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

THETA_NAMES = [f"theta{i}" for i in range(1, 10)]


class IdentifyError(Exception):
    """Identification refused: the message names what is wrong."""


# ---- signal processing ------------------------------------------------------------------


def zero_phase_lowpass(x: np.ndarray, T: float, fc: float) -> np.ndarray:
    """A zero-phase low-pass with the magnitude of a 4th-order Butterworth
    run forwards and backwards (|H|^2 = 1/(1 + (f/fc)^8)), in the frequency
    domain, the signal mirrored at both ends against edge effects."""
    n = len(x)
    pad = min(n - 1, int(round(1.0 / (fc * T))) * 4)
    xp = np.concatenate([2 * x[0] - x[pad:0:-1], x, 2 * x[-1] - x[-2 : -pad - 2 : -1]])
    f = np.fft.rfftfreq(len(xp), T)
    h = 1.0 / (1.0 + (f / fc) ** 8)
    y = np.fft.irfft(np.fft.rfft(xp) * h, len(xp))
    return y[pad : pad + n]


def lambda_filter(u: np.ndarray, T: float, lam: float) -> np.ndarray:
    """F = lambda/(s + lambda) on each column of u (samples along axis 0),
    discretised by the trapezoidal rule (Tustin), zero initial state:
    y_k = a y_{k-1} + b (u_k + u_{k-1}), a = (2 - lam T)/(2 + lam T),
    b = lam T/(2 + lam T)."""
    a = (2.0 - lam * T) / (2.0 + lam * T)
    b = lam * T / (2.0 + lam * T)
    v = np.empty_like(u)
    v[0] = b * u[0]
    v[1:] = b * (u[1:] + u[:-1])
    # y_k = a y_{k-1} + v_k in blocks: inside a block y = a^j (y0 + cumsum(v a^-j))
    y = np.empty_like(u)
    blk = max(1, min(len(u), int(20.0 / max(1e-12, -math.log(a))) if a > 0 else 1))
    prev = np.zeros(u.shape[1:])
    for s0 in range(0, len(u), blk):
        seg = v[s0 : s0 + blk]
        j = np.arange(1, len(seg) + 1).reshape((-1,) + (1,) * (u.ndim - 1))
        p = a**j
        y[s0 : s0 + blk] = p * (prev + np.cumsum(seg / p, axis=0))
        prev = y[s0 + len(seg) - 1]
    return y


#: A gap of missed periods up to this long is filled by a straight line and
#: kept: at 100 rad/s^2 the line is within 1e-4 rad of the arc, a tenth of a
#: 4000-count encoder's step.  Longer ones spoil the rows around them.
FILL_MAX_S = 0.003


def tick_grid(
    k: np.ndarray, at_write: bool = False
) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Records at ticks k (from 0, rising) on the grid of every tick:
    (grid, the grid index each record's positions were sampled at, the
    record whose torque was held at each grid tick, the gaps: rows of
    (first missed tick, how many)).  ``at_write``: a record's positions were
    read at the previous record's tick (Sensoray io: combined)."""
    grid = np.arange(int(k[-1]) + 1)
    kq = np.r_[k[0], k[:-1] + 1] if at_write else k
    held = np.searchsorted(k, grid, side="right") - 1
    d = np.diff(k) - 1
    at = np.nonzero(d > 0)[0]
    gaps = np.stack([k[at] + 1, d[at]], axis=1).astype(np.int64).reshape(-1, 2)
    return grid, kq, held, gaps


def spoiled_by_gaps(gaps: np.ndarray, n: int, T: float, smooth_hz: float, lam: float) -> np.ndarray:
    """Which of n samples the filtered rows of a long gap reach (gaps: rows
    of first missed sample, count): from 1/smooth_hz before it (the zero-
    phase low-pass reaches both ways) to that plus five time constants of
    the regression filter (5/lam) after it."""
    bad = np.zeros(n, bool)
    pre = int(math.ceil(1.0 / (smooth_hz * T)))
    post = pre + int(math.ceil(5.0 / (lam * T)))
    for start, count in gaps:  # a start outside [0, n): a gap beyond this part of a run
        if count * T > FILL_MAX_S + 1e-12:
            bad[max(0, start - pre) : max(0, start + count + post)] = True
    return bad


# ---- the fit ------------------------------------------------------------------------


@dataclass
class Fit:
    theta: np.ndarray
    theta_std: np.ndarray
    cond: float
    weights: Tuple[float, float]
    residual_rms: Tuple[float, float]
    rows: int


def _newey_west(X: np.ndarray, r: np.ndarray, lags: int) -> np.ndarray:
    g = X * r[:, None]
    S = g.T @ g
    for lag in range(1, lags + 1):
        w = 1.0 - lag / (lags + 1.0)
        G = g[lag:].T @ g[:-lag]
        S += w * (G + G.T)
    return S


def fit(
    Phi1: np.ndarray, y1: np.ndarray, Phi2: np.ndarray, T_row: float = 0.005, hac_s: float = 0.25
) -> Fit:
    """Weighted least squares over both rows (two passes: the second weights
    each row by 1/its residual RMS), on column-scaled regressors."""
    n = len(y1)
    if n < 20:
        raise IdentifyError(f"too few samples to fit ({n} rows after drop_s)")
    X = np.vstack([Phi1, Phi2])
    y = np.concatenate([y1, np.zeros(len(Phi2))])
    scale = np.sqrt(np.mean(X * X, axis=0))
    if np.any(scale == 0) or not np.all(np.isfinite(scale)):
        dead = [THETA_NAMES[i] for i in np.nonzero(~(scale > 0))[0]]
        raise IdentifyError(
            "the run does not excite " + ", ".join(dead) + " at all (its regressor column is zero)"
        )
    w = np.ones(2)
    for _ in range(2):
        W = np.concatenate([np.full(len(Phi1), w[0]), np.full(len(Phi2), w[1])])
        Xs = (X / scale) * W[:, None]
        ys = y * W
        sol, *_ = np.linalg.lstsq(Xs, ys, rcond=None)
        theta = sol / scale
        r = y - X @ theta
        rms = (float(np.sqrt(np.mean(r[:n] ** 2))), float(np.sqrt(np.mean(r[n:] ** 2))))
        w = np.array([1.0 / max(rms[0], 1e-15), 1.0 / max(rms[1], 1e-15)])
        w = w / w[0]
    sv = np.linalg.svd(Xs, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    # Newey-West covariance of the scaled solution, per row block
    rs = ys - Xs @ sol
    lags = max(1, int(round(hac_s / T_row)))
    A = np.linalg.pinv(Xs.T @ Xs)
    S = _newey_west(Xs[:n], rs[:n], lags) + _newey_west(Xs[n:], rs[n:], lags)
    cov = A @ S @ A
    std = np.sqrt(np.maximum(np.diag(cov), 0.0)) / scale
    return Fit(theta, std, cond, (float(w[0]), float(w[1])), rms, len(y))


def prediction_error(
    theta: Any, Phi1: np.ndarray, y1: np.ndarray, Phi2: np.ndarray
) -> Dict[str, float]:
    """Normalised prediction errors on a run the fit did not see: the
    filtered torque ||F tau - Phi1 theta|| / ||F tau||, and the pendulum row
    ||Phi2 theta|| / ||its gravity term th5 F[-s]||."""
    th = np.asarray(theta)
    e1 = float(np.linalg.norm(y1 - Phi1 @ th)) / max(float(np.linalg.norm(y1)), 1e-300)
    e2 = float(np.linalg.norm(Phi2 @ th)) / max(float(np.linalg.norm(Phi2[:, 4] * th[4])), 1e-300)
    return {"npe_torque": e1, "npe_pendulum": e2}


def consistency(
    theta: Sequence[float], theta_std: Optional[Sequence[float]] = None
) -> Dict[str, Any]:
    """Physical consistency of an identified theta.  A friction coefficient
    that comes out at or below zero but within two standard errors of zero
    (``theta_std``) is indistinguishable from a tiny positive one (theta7 of
    a well-made pendulum bearing): reported as a note on that check, not a
    refusal; one that is significantly negative is a refusal."""
    th = list(theta)
    std = list(theta_std) if theta_std is not None else [0.0] * len(th)
    nonpos = [i for i in range(5, 9) if not th[i] > 0]
    significant = [i for i in nonpos if not abs(th[i]) <= 2.0 * std[i]]
    friction = {"ok": not significant, "what": "theta6..theta9 > 0"}
    if nonpos and not significant:
        friction["note"] = ", ".join(
            f"theta{i + 1} = {th[i]:.3g} <= 0 but within two standard errors ({std[i]:.2g}) of zero"
            for i in nonpos
        )
    return {
        "M_positive_definite": {
            "ok": bool(th[0] * th[3] > th[2] ** 2),
            "what": "theta1·theta4 > theta3²",
            "value": th[0] * th[3] - th[2] ** 2,
        },
        "theta4_gt_theta2": {
            "ok": bool(th[3] > th[1]),
            "what": "theta4 > theta2 (a pendulum of point mass and rod about "
            "its pivot; Table I itself has theta4 < theta2, so this "
            "is reported, not required)",
            "value": th[3] - th[1],
            "required": False,
        },
        "positive_inertia_gravity": {
            "ok": bool(all(v > 0 for v in th[:5])),
            "what": "theta1..theta5 > 0",
        },
        "positive_friction": friction,
        "fl_region": {
            "ok": bool(th[3] < th[2]),
            "what": "theta4 < theta3 (tau_fl has a valid region, eq. 14)",
            "required": False,
        },
    }
