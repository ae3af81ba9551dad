"""Independent references for the design tests: python-control and scipy,
never furuta_rt.design.  The linearisation by central differences of the
numpy model (npref.accel), the ZOH by control.c2d and
scipy.signal.cont2discrete, the LQR by control.dlqr, and the MPC's QP
built here by its own stacking and solved exactly as a bounded least
squares (scipy.optimize.lsq_linear, BVLS)."""

from __future__ import annotations

from typing import Sequence, Tuple

import control
import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from oracle import npref


def jacobian(theta: Sequence[float], beta: float, q2: float, h: float = 1e-6):
    th = np.asarray(theta, float)

    def f(x, tau):
        dd = npref.accel(th, beta, x[:2], x[2:], tau)
        return np.array([x[2], x[3], dd[0], dd[1]])

    x0 = np.array([0.0, q2, 0.0, 0.0])
    A = np.zeros((4, 4))
    for j in range(4):
        d = np.zeros(4)
        d[j] = h
        A[:, j] = (f(x0 + d, 0.0) - f(x0 - d, 0.0)) / (2 * h)
    B = ((f(x0, h) - f(x0, -h)) / (2 * h)).reshape(4, 1)
    return A, B


def c2d_control(A, B, T) -> Tuple[np.ndarray, np.ndarray]:
    s = control.c2d(control.ss(A, B, np.eye(4), np.zeros((4, 1))), T, method="zoh")
    return np.asarray(s.A), np.asarray(s.B)


def c2d_scipy(A, B, T) -> Tuple[np.ndarray, np.ndarray]:
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), T, "zoh")
    return Ad, Bd


def dlqr(Ad, Bd, Q, R):
    K, S, E = control.dlqr(Ad, Bd, Q, R)
    return np.asarray(K), np.asarray(S), np.asarray(E)


def mpc_first_move(Ad, Bd, Q, R, N, e0, lo, hi) -> np.ndarray:
    """The exact minimiser v of sum e'Qe + v'Rv + e_N' P e_N over lo <= v <= hi."""
    P = np.asarray(control.dare(Ad, Bd, Q, R)[0])
    n = 4
    # the cost as || W (Phi e0 + Gam v) ||^2 + R ||v||^2
    rows_phi, rows_gam = [], []
    for k in range(1, N + 1):
        rows_phi.append(np.linalg.matrix_power(Ad, k))
        g = np.zeros((n, N))
        for j in range(k):
            g[:, j] = (np.linalg.matrix_power(Ad, k - 1 - j) @ Bd)[:, 0]
        rows_gam.append(g)
    Ws = [scipy.linalg.sqrtm(Q if k < N else P).real for k in range(1, N + 1)]
    Aw = np.vstack([W @ G for W, G in zip(Ws, rows_gam)] + [np.sqrt(R) * np.eye(N)])
    bw = np.concatenate([-(W @ Ph @ e0) for W, Ph in zip(Ws, rows_phi)] + [np.zeros(N)])
    res = scipy.optimize.lsq_linear(Aw, bw, bounds=(lo, hi), method="bvls", tol=1e-14)
    return res.x
