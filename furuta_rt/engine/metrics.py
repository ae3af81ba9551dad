"""The paper's performance indexes (Tables II and III) over a record array.

As docs/conventions.md pins them: trapezoidal rule over the 1 kHz samples in
[t1, t2], both ends included; IAE(t) and ISE(t) cumulative from t1; the
best-fit lines are least-squares fits l = m t + b against absolute time,
as numpy.polyfit(t, IAE, 1).  In simulation e is taken from the true
positions.  numpy only.
"""

from __future__ import annotations

from typing import Dict, Optional, Tuple

import numpy as np

WINDOW_TOL_S = 1e-9


def uses_measured(rec: np.ndarray) -> bool:
    """True positions exist only in simulation; on hardware they are NaN."""
    return len(rec) > 0 and bool(np.isnan(rec["q1"]).all())


def errors(rec: np.ndarray, measured: Optional[bool] = None) -> Tuple[np.ndarray, np.ndarray]:
    """e1 = q_d1 - q1, e2 = 0 - q2: the true positions in simulation, the
    measured ones on hardware (or when measured=True)."""
    if measured is None:
        measured = uses_measured(rec)
    q1 = rec["q1_m"] if measured else rec["q1"]
    q2 = rec["q2_m"] if measured else rec["q2"]
    return rec["qd1"] - q1, -q2


def cumtrapz(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Cumulative trapezoid, starting at 0."""
    out = np.zeros_like(f, dtype=float)
    if len(f) > 1:
        out[1:] = np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))
    return out


def window_mask(t: np.ndarray, t1: float, t2: float) -> np.ndarray:
    return (t >= t1 - WINDOW_TOL_S) & (t <= t2 + WINDOW_TOL_S)


def indexes(
    t: np.ndarray, e1: np.ndarray, e2: np.ndarray, tau: np.ndarray, t1: float, t2: float
) -> Dict[str, object]:
    """MAV{e}, RMS{e}, RMS{tau}, IAE(t2), ISE(t2) and the fit lines."""
    m = window_mask(t, t1, t2)
    if m.sum() < 2:
        raise ValueError(f"the window [{t1}, {t2}] s holds fewer than two samples")
    tw = t[m]
    abs_e = np.abs(e1[m]) + np.abs(e2[m])
    sq_e = e1[m] ** 2 + e2[m] ** 2
    iae = cumtrapz(tw, abs_e)
    ise = cumtrapz(tw, sq_e)
    span = t2 - t1
    tau_sq = cumtrapz(tw, tau[m] ** 2)[-1]
    iae_m, iae_b = np.polyfit(tw, iae, 1)
    ise_m, ise_b = np.polyfit(tw, ise, 1)
    return {
        "mav_e": float(iae[-1] / span),
        "rms_e": float(np.sqrt(ise[-1] / span)),
        "rms_tau": float(np.sqrt(tau_sq / span)),
        "iae": float(iae[-1]),
        "ise": float(ise[-1]),
        "iae_fit": {"m": float(iae_m), "b": float(iae_b)},
        "ise_fit": {"m": float(ise_m), "b": float(ise_b)},
        "window": [float(t1), float(t2)],
    }


def curves(rec: np.ndarray, t1: float, t2: float) -> Dict[str, np.ndarray]:
    """IAE(t) and ISE(t) over the window, for plots."""
    e1, e2 = errors(rec)
    m = window_mask(rec["t"], t1, t2)
    tw = rec["t"][m]
    return {
        "t": tw,
        "iae": cumtrapz(tw, np.abs(e1[m]) + np.abs(e2[m])),
        "ise": cumtrapz(tw, e1[m] ** 2 + e2[m] ** 2),
    }


def run_indexes(rec: np.ndarray, t1: float, t2: float) -> Dict[str, object]:
    """The indexes of a run's records (positions as :func:`errors` picks
    them, applied torque)."""
    e1, e2 = errors(rec)
    out = indexes(rec["t"], e1, e2, rec["tau"], t1, t2)
    out["positions"] = "measured" if uses_measured(rec) else "true"
    return out
