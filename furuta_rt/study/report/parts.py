"""What the torque of a run is made of: the part that reaches tau through
the gains and the part through the Coulomb compensation tanh(beta dq)."""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from furuta_rt import params
from furuta_rt.config.types import Config, ControllerOt
from furuta_rt.controllers import analysis
from furuta_rt.engine import experiment, metrics
from furuta_rt.study.report.tables import num_or_none

# ---------------------------------------------------------------------------
# What the torque is made of
# ---------------------------------------------------------------------------


def _coulomb_part_fl(
    th: Sequence[float], beta: float, q2: np.ndarray, dq1: np.ndarray, dq2: np.ndarray
) -> np.ndarray:
    """The Coulomb compensation in τ_fl (11): (fz1 + fz2)_Coulomb / (−(gz1 + gz2)), fz_C = −M⁻¹ f_c."""
    s, c = np.sin(q2), np.cos(q2)
    m11, m12, m22 = th[0] + th[1] * s * s, th[2] * c, th[3]
    det = m11 * m22 - m12 * m12
    f1, f2 = th[7] * np.tanh(beta * dq1), th[8] * np.tanh(beta * dq2)
    fz1 = -(m22 * f1 - m12 * f2) / det
    fz2 = -(-m12 * f1 + m11 * f2) / det
    return (fz1 + fz2) / (-analysis.gz_sum(th, q2))


def _ot_G_N(th: Sequence[float], ot: ControllerOt, q2: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """G(q2), N(q2) of (56)."""
    s, c = np.sin(q2), np.cos(q2)
    th_den = th[1] if ot.variant == "printed" else th[3]
    m11 = th[0] + th[1] * s * s
    G = (m11 * ot.h - th[2] * ot.r_star) / (th[2] * ot.h * c * c - th_den * ot.r_star)
    N = (m11 - G * th[2] * c * c) / ot.r_star
    return G, N


def _parts(
    cfg: Config, q2: np.ndarray, dq1: np.ndarray, dq2: np.ndarray
) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """(gain × velocity-estimate part, Coulomb-compensation part or None) of the configured τ."""
    th = params.theta(cfg)
    beta = float(cfg.model.beta)
    ctrl = cfg.controller
    if ctrl.kind == "fl":
        g = ctrl.fl
        den = -analysis.gz_sum(th, q2)
        vel = ((g.delta1 + g.kp) * dq1 + (g.delta2 + g.kp) * dq2) / den
        return vel, _coulomb_part_fl(th, beta, q2, dq1, dq2)
    if ctrl.kind == "ot":
        ot = ctrl.ot
        G, N = _ot_G_N(th, ot, q2)
        c = np.cos(q2)
        vel = (
            -ot.k1 * N * (ot.r_star * dq1 + ot.h * c * dq2)
            - N * ot.k3 * dq2
            + th[5] * dq1
            - G * c * th[6] * dq2
        )
        coul = th[7] * np.tanh(beta * dq1) - G * c * th[8] * np.tanh(beta * dq2)
        return vel, coul
    kd1, kd2 = ctrl.pid.k_pd[2:]
    return kd1 * dq1 + kd2 * dq2, None


PART_NAMES = {
    "fl": (
        "((Δ1 + K_p) q̇1 + (Δ2 + K_p) q̇2) / (−(g_z1 + g_z2)) of (9)–(11)",
        "Coulomb compensation in f_z1 + f_z2 of (11)",
    ),
    "ot": (
        "−K1 N (r* q̇1 + h cos q2 q̇2) − K3 N q̇2 + θ6 q̇1 − G cos q2 θ7 q̇2 of (56)",
        "Coulomb compensation θ8 tanh(β q̇1) − G cos q2 θ9 tanh(β q̇2) of (56)",
    ),
    "pid": ("k_d1 q̇1 + k_d2 q̇2 of (49)", None),
}


def torque_parts(result: experiment.RunResult, cfg: Config) -> Dict[str, Any]:
    """How much of τ the noise of the velocity estimate makes, and by which path.

    The noise is n = q̇_est − (q_k − q_{k−1})/T of the *true* recorded
    positions (the backward difference of the true positions differs from
    the true velocity by O(T q̈), ~0.01 rad/s here, against the 1.57 rad/s of
    one encoder count).  Over the window, RMS of: τ; n (per joint); the
    gains times n (the part of τ linear in the velocity estimate, with its
    coefficients at the measured q2); and, for τ_fl and τ_ot, the change of
    the Coulomb compensation, c(q̇_est) − c(q̇_true).  Also one encoder count
    in (60), Δ/T, and β Δ/T.
    """
    rec = result.records
    t1, t2 = cfg.experiment.window_s
    m = metrics.window_mask(rec["t"], t1, t2)
    kind = cfg.controller.kind
    T = float(cfg.loop.period_s)
    true = [np.diff(rec[k], prepend=rec[k][:1]) / T for k in ("q1", "q2")]
    q2 = rec["q2_m"][m]
    est = (rec["dq1_est"][m], rec["dq2_est"][m])
    tru = (true[0][m], true[1][m])
    v_est, c_est = _parts(cfg, q2, *est)
    v_tru, c_tru = _parts(cfg, q2, *tru)
    tw = rec["t"][m]
    span = t2 - t1

    def rms(v: Optional[np.ndarray]) -> Optional[float]:
        if v is None or len(v) < 2:
            return None
        return num_or_none(math.sqrt(metrics.cumtrapz(tw, v * v)[-1] / span))

    cpr = int(cfg.plant.counts_per_rev)
    step = (2.0 * math.pi / cpr) / T if cpr else 0.0
    vname, cname = PART_NAMES[kind]
    return {
        "velocity_part": vname,
        "coulomb_part": cname,
        "rms_tau": rms(rec["tau"][m]),
        "rms_velocity_noise_rad_s": [rms(est[0] - tru[0]), rms(est[1] - tru[1])],
        "rms_noise_through_gains": rms(v_est - v_tru),
        "rms_noise_through_coulomb": None if c_est is None else rms(c_est - c_tru),
        "count_step_rad_s": step,
        "beta_times_count_step": float(cfg.model.beta) * step,
    }
