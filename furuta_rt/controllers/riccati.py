"""The discrete algebraic Riccati equation by the structure-preserving
doubling algorithm (Chu, Fan, Lin and Wang, "Structure-preserving algorithms
for periodic discrete-time algebraic Riccati equations", Int. J. Control
77(8), 2004), numpy only: the LQR and the MPC's terminal cost
(`controllers.lqr.dare`) and the steady-state Kalman gain
(`kalman.steady_state_gain`, the dual problem) share it.

In the form X = Aᵀ X (I + G X)⁻¹ A + H: X_{2k} from X_k, so it converges in
a few tens of steps where the plain recursion needs as many as the slowest
closed-loop pole takes (10⁵ steps for a slow Kalman filter)."""

from __future__ import annotations

from typing import Optional

import numpy as np

MAX_DOUBLINGS = 200


def doubling(
    A: np.ndarray, G: np.ndarray, H: np.ndarray, rtol: float = 1e-15
) -> Optional[np.ndarray]:
    """The stabilising X of X = Aᵀ X (I + G X)⁻¹ A + H (G, H symmetric), or
    None if the doubling does not converge (not stabilisable or not
    detectable) within MAX_DOUBLINGS.

    Converged when every entry has settled to rtol of itself: the filter's X
    spans ten decades (X[0, 0] is 2·10⁻¹¹ of X[2, 2] for q = 10⁶ at 4000
    counts/rev), so a test against the largest entry would stop while the
    small ones still move; once A_k has gone to zero the updates are exactly
    zero."""
    Ak, Gk, Xk = A.copy(), G.copy(), H.copy()
    eye = np.eye(A.shape[0])
    for _ in range(MAX_DOUBLINGS):
        W = eye + Gk @ Xk
        WA = np.linalg.solve(W, Ak)
        WG = np.linalg.solve(W, Gk)
        X_next = Xk + Ak.T @ Xk @ WA
        Gk = Gk + Ak @ WG @ Ak.T
        Ak = Ak @ WA
        X_next = 0.5 * (X_next + X_next.T)
        Gk = 0.5 * (Gk + Gk.T)
        if not np.all(np.isfinite(X_next)):
            return None
        done = bool(np.all(np.abs(X_next - Xk) <= rtol * np.abs(X_next)))
        Xk = X_next
        if done:
            return Xk
    return None
