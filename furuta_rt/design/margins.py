"""What `furuta-rt design lqr` says of a design: the loop broken at the
plant input, L(z) = K (zI - Ad)^-1 Bd on the unit circle, its smallest
return difference min |1 + L| (the disk margin: every gain in
[1/(1 + m), 1/(1 - m)] and every phase within 2 asin(m/2) keeps the loop
stable), the classic gain-crossover phase margin, and the expected RMS
torque on the configured trajectory (a free-run on the nominal model)."""

from __future__ import annotations

import math
from typing import Any, Dict, Mapping

import numpy as np

from furuta_rt.design import lqr


def loop_gain(d: lqr.Design, n: int = 4000) -> Dict[str, np.ndarray]:
    T = d.lin.period_s
    w = np.logspace(-2, math.log10(math.pi / T), n)  # rad/s up to Nyquist
    z = np.exp(1j * w * T)
    Ad, Bd, K = d.lin.Ad, d.lin.Bd, d.K
    L = np.array([(K @ np.linalg.solve(zz * np.eye(4) - Ad, Bd))[0, 0] for zz in z])
    return {"w": w, "L": L}


def margins(d: lqr.Design) -> Dict[str, Any]:
    lg = loop_gain(d)
    w, L = lg["w"], lg["L"]
    rd = np.abs(1.0 + L)
    i = int(np.argmin(rd))
    m = float(rd[i])
    out: Dict[str, Any] = {
        "return_difference_min": m,
        "at_rad_s": float(w[i]),
        "disk_gain_margin": [1.0 / (1.0 + m), (1.0 / (1.0 - m)) if m < 1 else math.inf],
        "disk_phase_margin_deg": math.degrees(2 * math.asin(min(1.0, m / 2))),
    }
    mag = np.abs(L)
    cross = np.where((mag[:-1] - 1.0) * (mag[1:] - 1.0) < 0)[0]
    pms = [180.0 + math.degrees(float(np.angle(L[k]))) for k in cross]
    pms = [(p + 180.0) % 360.0 - 180.0 for p in pms]
    out["phase_margin_deg"] = min((abs(p) for p in pms), default=None)
    out["crossover_rad_s"] = [float(w[k]) for k in cross]
    return out


def expected_rms_torque(cfg: Mapping[str, Any]) -> Dict[str, Any]:
    """The configured experiment free-run on the nominal model (the plant's
    model set to the controllers' model): rms_tau, rms_e and the peak torque
    over experiment.window_s."""
    from furuta_rt.study import experiment  # the engine, only when asked

    nominal = {**cfg, "plant": {**cfg["plant"], "model": {}}}
    r = experiment.free_run(nominal)
    s = experiment.summary(r)
    return {
        "rms_tau_nm": s["rms_tau"],
        "rms_e_rad": s["rms_e"],
        "peak_tau_nm": float(np.nanmax(np.abs(r.records["tau"]))),
        "state": s["state"],
        "window_s": list(cfg["experiment"]["window_s"]),
    }
