"""The torque a PFL swing-up would need at the bottom of its last swing
(params.swingup_gains.bottom_torque_nm, docs/swing-up.md) against the numpy
model of eqs. (1)-(4), and that the torque law catches the heavy corner far
above it at 2 N·m, so the config check no longer warns about it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import CONFIGS
from oracle import npref

from furuta_rt import config
from furuta_rt.engine import checks, experiment, swingup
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


HEAVY_SETS = [f"plant.model.theta{i + 1}={float(HEAVY[i])!r}" for i in range(9)]


@pytest.mark.parametrize("identified", [False, True], ids=["table1", "identified"])
@pytest.mark.parametrize("method", ["filtered", "kalman"])
def test_heavy_corner_is_caught_at_2_nm_without_a_warning(identified, method):
    """The corner that needs 3.40 N·m to hold the arm through the bottom
    (1.7 x the swing-up's 2 N·m; the PFL law caught 46 % of its runs with the
    identified model) is caught within 10 s from 3 hanging starts with the
    arm inside pi, and the check does not warn about the torque limit."""
    model = [f"model.theta{i + 1}={float(HEAVY[i])!r}" for i in range(9)] if identified else []
    # the operator's q2 limit inside tau_fl's region of the model, as the map's
    th = HEAVY if identified else TH
    q2_limit = round(min(0.5, 0.9 * math.acos(th[3] / th[2])), 4)
    sets = [
        *HEAVY_SETS,
        *model,
        "plant.counts_per_rev=1000",
        f"velocity.method={method}",
        "velocity.cutoff_hz=50",
        "swing_up.tau_max_nm=2",
        f"safety.q2_limit_rad={q2_limit}",
        "experiment.duration_s=2",
    ]
    assert not [w for w in warnings_of(sets) if w.path == "swing_up.tau_max_nm"]
    for q1, q2 in ((0.1, math.pi - 0.05), (-0.15, math.pi + 0.08), (0.0, math.pi)):
        cfg = config.load_config(
            CONFIGS / "paper" / "fl-fast.yaml",
            [
                "arming.mode=swing_up",
                *sets,
                f"plant.initial_state.q1_rad={q1}",
                f"plant.initial_state.q2_rad={q2}",
            ],
        )
        s = swingup.summary(cfg, experiment.free_run(cfg).records)
        assert s["caught"] and s["time_to_catch_s"] <= 10.0, (q1, q2, s)
        assert s["q1_max_rad"] <= math.pi, s
