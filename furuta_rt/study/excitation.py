"""Whether an identification run's data can identify theta (issue 21,
item 14): :func:`cannot_identify` says why not, or None.

A run driven by a loop closed on the pendulum (fl or pid holding it
upright) feeds the torque back from the measured state: the regressor's
errors then correlate with the torque, and least squares is biased while
its standard errors look small (an upright fl run gave theta3..theta5 7 %
low with 1.1-1.5 % errors and every check "ok").  Such runs are refused,
by the controller named in a log's header and, whatever the header says,
by the data: how much of the torque the arm reference explains, and how
much the pendulum moves.  The thresholds sit between what the multisine
excitation gives and what a closed-loop run gives, measured on the
simulated rig (tests/study/test_excitation_check.py).
"""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np

#: an excitation whose pendulum moves less than this (RMS about its mean,
#: rad) leaves theta3..theta5 to the noise: the multisine swings it 0.3-0.5
MIN_PENDULUM_RMS_RAD = 0.03  # closed-loop slow runs: 0.04; a rig at rest: ~0
#: the share of the torque's variance the arm reference explains (least
#: squares on q_d1, dq_d1).  Measured on the simulated rig: the arm PD on the
#: multisine 0.13-0.18 (Table I and a rig 20-30 % off it); loops closed on
#: the pendulum (fl, pid, ot upright, fast and slow) 0.0003-0.015.  The
#: bound sits 4x under the one and 2x over the other
MIN_REFERENCE_SHARE = 0.03


def reference_share(run: Any, T: float = 1e-3) -> float:
    """R² of the torque on the arm reference (q_d1, its rate, a constant)."""
    tau = run.tau - np.mean(run.tau)
    den = float(np.sum(tau * tau))
    if den <= 0 or len(tau) < 3:
        return 0.0
    t = np.asarray(run.t, float)
    rate = np.gradient(run.qd1, t) if np.all(np.diff(t) > 0) else np.gradient(run.qd1, T)
    X = np.stack([run.qd1 - np.mean(run.qd1), rate, np.ones_like(tau)], 1)
    c, *_ = np.linalg.lstsq(X, tau, rcond=None)
    return float(1.0 - np.sum((tau - X @ c) ** 2) / den)


def with_controller(run: Any, hdr_cfg: Any) -> Any:
    """run, with the controller kind of its log's config (if it names one)."""
    ctrl = hdr_cfg.get("controller") if isinstance(hdr_cfg, dict) else None
    run.controller = str(ctrl.get("kind", "")) if isinstance(ctrl, dict) else ""
    return run


def never_engaged(run: Any, what: str) -> Optional[str]:
    if run.tripped != "never engaged":
        return None
    return (
        f"the {what} run ({run.source}) never engaged: no record has control engaged "
        "(the catch window around the hanging pendulum was never held: was it at "
        "rest, and is backend.s626.pendulum_at_start hanging?), so there is nothing "
        "to fit; identify.* is not the cause"
    )


def cannot_identify(run: Any, what: str, T: float = 1e-3) -> Optional[str]:
    """Refuse a run whose data cannot identify theta: one driven by a loop
    closed on the pendulum (its torque is fed back from the measured state,
    so the regressor's errors correlate with the torque and the fit is
    biased while its standard errors look small: an upright fl run gave
    theta3..theta5 7 % low at 1.5 %), or too little pendulum motion."""
    dq = 2 * math.pi / 4000
    if np.ptp(run.qd1) < 1e-9 or np.std(run.q1) < 5 * dq or np.std(run.q2) < 5 * dq:
        return (
            f"the {what} run ({run.source}) has no excitation: the arm "
            f"reference spans {np.ptp(run.qd1):.3g} rad, the arm moved "
            f"{np.std(run.q1):.3g} rad RMS and the pendulum {np.std(run.q2):.3g} "
            "rad RMS; identification needs the multisine of `furuta-rt "
            "identify` (reference.shape: multisine)"
        )
    if run.controller and run.controller != "armpd":
        return (
            f"the {what} run ({run.source}) is a closed-loop run of controller "
            f"{run.controller}: its torque is fed back from the pendulum's state, so "
            "the fit would be biased with errors that look small. Identify from "
            "the excitation `furuta-rt identify` runs (controller armpd on a multisine)"
        )
    rms = float(np.std(run.q2))
    if rms < MIN_PENDULUM_RMS_RAD:
        return (
            f"the {what} run ({run.source}) moves the pendulum {rms:.3g} rad RMS, under "
            f"{MIN_PENDULUM_RMS_RAD:g} rad: too little to tell theta3..theta5 apart "
            "(raise identify.arm_amplitude_rad, or the tones' frequencies)"
        )
    share = reference_share(run, T)
    if share < MIN_REFERENCE_SHARE:
        return (
            f"the {what} run ({run.source}): the arm reference explains {share:.1%} of "
            f"the torque's variance (under {MIN_REFERENCE_SHARE:.0%}): the torque "
            "follows the measured state, not the excitation (a loop closed on the "
            "pendulum), and the fit would be biased. Identify from the excitation "
            "`furuta-rt identify` runs"
        )
    return None
