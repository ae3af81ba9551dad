"""An independent numpy implementation of the filtered-regression fit
(furuta_rt/identify.py is checked against it, never against itself).

Where identify.py writes the two rows of the linear-in-parameters model out
by hand, this builds each column from the model's matrices as printed
(M, C, g, f_v, f_c of eq. (1), vectorised here from npref's definitions)
with theta = e_j: M q'' = d/dt(M q') - M' q', so the filtered row j is
  lambda (M_j q' - F[M_j q']) + F[-M_j' q' + C_j q' + g_j + fv_j + fc_j],
with M_j' = dM_j/dq2 q2' by a central difference in q2.  The filter is a
plain sample-by-sample recursion, the smoothing its own FFT code, the
weighted least squares the normal equations.
"""

from __future__ import annotations

import math
from typing import Dict, Tuple

import numpy as np


def _M(th: np.ndarray, q2: np.ndarray) -> np.ndarray:
    s, c = np.sin(q2), np.cos(q2)
    out = np.empty(q2.shape + (2, 2))
    out[..., 0, 0] = th[0] + th[1] * s * s
    out[..., 0, 1] = out[..., 1, 0] = th[2] * c
    out[..., 1, 1] = th[3]
    return out


def _C(th: np.ndarray, q2: np.ndarray, dq1: np.ndarray, dq2: np.ndarray) -> np.ndarray:
    s, s2 = np.sin(q2), np.sin(2.0 * q2)
    out = np.zeros(q2.shape + (2, 2))
    out[..., 0, 0] = 0.5 * th[1] * dq2 * s2
    out[..., 0, 1] = -th[2] * dq2 * s + 0.5 * th[1] * dq1 * s2
    out[..., 1, 0] = -0.5 * th[1] * dq1 * s2
    return out


def _rest(th: np.ndarray, beta: float, q2: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """g + f_v + f_c (N x 2)."""
    g = np.stack([np.zeros_like(q2), -th[4] * np.sin(q2)], axis=-1)
    fv = np.stack([th[5] * dq[:, 0], th[6] * dq[:, 1]], axis=-1)
    fc = np.stack([th[7] * np.tanh(beta * dq[:, 0]), th[8] * np.tanh(beta * dq[:, 1])], axis=-1)
    return g + fv + fc


def smooth(x: np.ndarray, T: float, fc: float) -> np.ndarray:
    """Zero-phase |H|^2 = 1/(1 + (f/fc)^8), odd mirror extension at both ends."""
    n = len(x)
    m = min(n - 1, 4 * int(round(1.0 / (fc * T))))
    head = 2.0 * x[0] - x[1 : m + 1][::-1]
    tail = 2.0 * x[-1] - x[n - m - 1 : n - 1][::-1]
    ext = np.concatenate([head, x, tail])
    X = np.fft.rfft(ext)
    f = np.arange(len(X)) / (len(ext) * T)
    return np.fft.irfft(X / (1.0 + (f / fc) ** 8), len(ext))[m : m + n]


def lam_filter(u: np.ndarray, T: float, lam: float) -> np.ndarray:
    """lambda/(s + lambda) by Tustin, one sample at a time, from rest."""
    a = (2.0 - lam * T) / (2.0 + lam * T)
    b = lam * T / (2.0 + lam * T)
    y = np.zeros_like(u)
    prev_u = np.zeros(u.shape[1:])
    prev_y = np.zeros(u.shape[1:])
    for k in range(len(u)):
        prev_y = a * prev_y + b * (u[k] + prev_u)
        prev_u = u[k]
        y[k] = prev_y
    return y


def regressor(
    q1: np.ndarray,
    q2: np.ndarray,
    tau: np.ndarray,
    T: float,
    beta: float,
    smooth_hz: float,
    lam: float,
    drop_s: float,
    tau_delay: float = 0.5,
    decimate_s: float = 0.005,
) -> Tuple[np.ndarray, np.ndarray]:
    """(X, y): both rows of every kept sample, X @ theta ~ y."""
    k = np.arange(len(tau), dtype=float)
    tau_al = np.interp(k, k + tau_delay, tau)
    q1s, q2s = smooth(q1, T, smooth_hz), smooth(q2, T, smooth_hz)
    taus = smooth(tau_al, T, smooth_hz)
    dq = np.stack([np.gradient(q1s, T), np.gradient(q2s, T)], axis=1)
    n = len(q1s)
    eps = 1e-6
    # per column j: the term under d/dt (M_j dq) and the rest, both (n, 2)
    hs, rs = [], []
    for j in range(9):
        e = np.zeros(9)
        e[j] = 1.0
        Mj = _M(e, q2s)
        dMj = (_M(e, q2s + eps) - _M(e, q2s - eps)) / (2 * eps) * dq[:, 1, None, None]
        hs.append(np.einsum("nij,nj->ni", Mj, dq))
        Cj = _C(e, q2s, dq[:, 0], dq[:, 1])
        rs.append(
            -np.einsum("nij,nj->ni", dMj, dq)
            + np.einsum("nij,nj->ni", Cj, dq)
            + _rest(e, beta, q2s, dq)
        )
    H = np.stack(hs, axis=2)  # (n, 2, 9)
    R = np.stack(rs, axis=2)
    U = np.stack([taus, np.zeros(n)], axis=1)
    FH = lam_filter(H, T, lam)
    FR = lam_filter(R, T, lam)
    FU = lam_filter(U, T, lam)
    X = lam * (H - FH) + FR
    i0 = int(round(drop_s / T))
    step = max(1, int(round(decimate_s / T)))
    sel = np.arange(i0, n - i0, step)
    return (np.concatenate([X[sel, 0, :], X[sel, 1, :]]), np.concatenate([FU[sel, 0], FU[sel, 1]]))


def fit(X: np.ndarray, y: np.ndarray) -> Dict[str, float]:
    """Two-pass weighted least squares by the normal equations: the rows of
    the pendulum (second half) weighted by the ratio of the residual RMS of
    the first pass; columns scaled to unit RMS first."""
    n = len(y) // 2
    scale = np.sqrt((X**2).mean(axis=0))
    Z = X / scale
    w2 = 1.0
    for _ in range(2):
        W = np.r_[np.ones(n), np.full(len(y) - n, w2)]
        A = (Z * W[:, None] ** 2).T @ Z
        b = (Z * W[:, None] ** 2).T @ y
        sol = np.linalg.solve(A, b)
        r = y - Z @ sol
        w2 = math.sqrt((r[:n] ** 2).mean()) / math.sqrt((r[n:] ** 2).mean())
    sv = np.linalg.svd(Z * W[:, None], compute_uv=False)  # the last solve's weights
    return {"theta": sol / scale, "cond": float(sv[0] / sv[-1])}
