"""The torque the swing-up's PFL needs at the bottom of its last swing
(params.swingup_gains.bottom_torque_nm, docs/swing-up.md) against the numpy
model of eqs. (1)-(4), and the config check's warning when the swing-up's
torque limit is far below it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import CONFIGS
from oracle import npref

from furuta_rt import config
from furuta_rt.engine import checks
from furuta_rt.params import swingup_gains

TH = np.array(config.THETA_PAPER)
#: the box's corner the swing-up fails on (theta3, theta5 high, theta4 low)
HEAVY = TH * np.array([1.15, 1.15, 1.15, 0.85, 1.15, 1.15, 1.15, 1.15, 1.15])


def hold_torque(theta, beta=100.0, n=400):
    """max over the E = 0 swing (arm at rest) of the torque that makes
    ddq1 = 0: -f_z1/g_z1 of the numpy model, friction included."""
    out = 0.0
    for q2 in np.linspace(1e-3, math.pi - 1e-3, n):
        dq2 = math.sqrt(2.0 * theta[4] * (1.0 - math.cos(q2)) / theta[3])
        f = npref.fz(theta, beta, [0.0, q2], [0.0, dq2])
        g = npref.gz(theta, [0.0, q2])
        out = max(out, abs(f[0] / g[0]))
    return out


@pytest.mark.parametrize("theta", [TH, HEAVY, TH * 0.9], ids=["table1", "heavy", "scaled"])
def test_bottom_torque_is_the_models_hold_torque(theta):
    # friction (theta6..9) is left out of the closed form: within 3 %
    assert swingup_gains.bottom_torque_nm(list(theta)) == pytest.approx(
        hold_torque(theta), rel=0.03
    )
    assert swingup_gains.bottom_torque_nm(list(TH)) == pytest.approx(2.19, abs=0.01)


def warnings_of(sets):
    cfg = config.load_config(CONFIGS / "paper" / "fl-fast.yaml", ["arming.mode=swing_up", *sets])
    return [f for f in checks.findings(cfg) if f.level == "warning"]


def test_check_warns_when_the_torque_limit_is_far_below_the_bottom_torque():
    heavy = [f"model.theta{i + 1}={float(HEAVY[i])!r}" for i in range(9)]
    q2 = "safety.q2_limit_rad=0.5"
    assert not [w for w in warnings_of([q2]) if "bottom" in w.allowed]  # Table I at 2 N·m
    got = [w for w in warnings_of([*heavy, q2]) if "bottom" in w.allowed]
    assert len(got) == 1 and got[0].path == "swing_up.tau_max_nm"
    assert "needs 3.40 N·m" in got[0].allowed and "at least 2.27 N·m" in got[0].allowed
    assert not [
        w for w in warnings_of([*heavy, q2, "swing_up.tau_max_nm=2.5"]) if "bottom" in w.allowed
    ]
