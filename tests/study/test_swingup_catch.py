"""The catch into each upright controller and the fall-back re-catch after
a push, through the C batch (csrc/batch.c), on the model's plant and on a
corner of the +-15 % box; and a seeded few-corner subset of the swing-up
map of docs/swing-up.md (tools/swingup_box.py) held to its targets.

Every upright kind of the controller registry is tried (fl, pid, ot and
issue 23's lqr and mpc today), so a controller unit added there is caught
into, pushed and re-caught here without a new test: it needs a `configs/paper/<kind>-fast.yaml`, or runs
from fl-fast's with `controller.kind` set."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
from conftest import CONFIGS

from furuta_rt import config, controllers
from furuta_rt.study import sweep_exec

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import swingup_box  # noqa: E402

UPRIGHT = sorted(k.name for k in controllers.REGISTRY.values() if not k.hanging and k.keys)
CORNER = [0.88, 1.13, 0.9, 1.1, 0.87, 1.14, 1.15, 0.86, 0.9]  # issue 24's rig


def kind_cfg(kind: str, method: str, corner: bool, push: bool = True):
    path = CONFIGS / "paper" / f"{kind}-fast.yaml"
    sets = [f"controller.kind={kind}"] if not path.exists() else []
    sets += [f"{k}={v}" for k, v in swingup_box.SET.items() if not isinstance(v, list)]
    sets += ["experiment.window_s=[0,6.5]", f"velocity.method={method}"]
    sets += ["plant.initial_state.q2_rad=3.1", "plant.initial_state.q1_rad=0.1"]
    if not push:
        sets.append("plant.push.duration_s=0")
    if corner:
        th = config.THETA_PAPER
        sets += [f"plant.model.theta{i + 1}={th[i] * f!r}" for i, f in enumerate(CORNER)]
    base = path if path.exists() else CONFIGS / "paper" / "fl-fast.yaml"
    return config.load_config(base, sets)


@pytest.mark.parametrize("kind", UPRIGHT)
@pytest.mark.parametrize("method", ["filtered", "kalman"])
@pytest.mark.parametrize("corner", [False, True], ids=["model", "corner"])
def test_catch_into_each_controller_and_recatch_after_a_push(
    kind: str, method: str, corner: bool
) -> None:
    # Known: the encoder_stuck check can false-trip a pendulum that a
    # controller with Table I's model holds still off upright on a corner
    # rig (its model predicts a fall the plant does not make): 87 of the
    # map's 30,240 runs.  This case (lqr, kalman, corner) tripped so on the
    # swing-up branch's build and does not on main's, whose plant rounds
    # differently in the last bit (envs3's angle-addition series): the
    # trip sits on a knife's edge.  The check's, not the swing-up's
    # (csrc/loop.c stuck_check; docs/swing-up.md).
    cfg = kind_cfg(kind, method, corner)
    row = sweep_exec.run_batch([(0, cfg)], lanes=1)[0][1]
    assert row["error"] == "", row["error"]
    assert row["swingup.caught"] and row["swingup.time_to_catch_s"] <= 10.0
    assert row["swingup.q1_max_rad"] <= math.pi
    assert row["swingup.tau_max_nm"] <= cfg.swing_up.tau_max_nm + 1e-12
    if math.isfinite(row["swingup.push_fell_t_s"]):
        assert row["swingup.recatch_s"] <= 5.0
    else:  # held through the push, or fell before it and was caught again
        assert row["swingup.catches"] == row["swingup.falls"] + 1
    assert row["state"] == "COMPLETED" and row["trip_cause"] == "none"


def test_without_a_push_each_controller_holds_the_catch():
    for kind in UPRIGHT:
        row = sweep_exec.run_batch([(0, kind_cfg(kind, "kalman", False, push=False))])[0][1]
        assert row["swingup.caught"] and row["swingup.falls"] == 0, kind
        assert row["state"] == "COMPLETED", kind


def box_subset() -> tuple:
    """A seeded few-corner subset of the map (the spec of
    configs/sweeps/swingup-box.yaml): 8 corners, each with Table I's and its
    own model, both estimates, 2 hanging starts: (runs, caught within 10 s
    with |q1| <= pi, pushes past the fall-back bound, re-caught within 5 s)."""
    spec = swingup_box.spec(0, ["filtered", "kalman"], corners_only=0)
    z = spec["zip"]
    n = len(z["model.theta1"]) // 2
    pick = [0, 73, 146, 219, 292, 365, 438, 511]  # spread over the 512 corners
    rows = [i for i in pick] + [n + i for i in pick]
    base = config.load_config(CONFIGS / "paper" / "fl-fast.yaml", [])
    items = []
    for method in ("filtered", "kalman"):
        for r in rows:
            for q1, q2 in ((0.1, math.pi - 0.05), (-0.15, math.pi + 0.08)):
                sets = {**spec["set"], **{k: v[r] for k, v in z.items()}}
                sets.update(
                    {
                        "velocity.method": method,
                        "plant.initial_state.q1_rad": q1,
                        "plant.initial_state.q2_rad": q2,
                    }
                )
                items.append((len(items), sets))
    got = dict(sweep_exec.run_batch(items, lanes=8, base=base))
    good = [
        r
        for r in got.values()
        if not r["error"]
        and r["swingup.caught"]
        and r["swingup.time_to_catch_s"] <= 10.0
        and r["swingup.q1_max_rad"] <= math.pi
    ]
    fell = [r for r in got.values() if not r["error"] and math.isfinite(r["swingup.push_fell_t_s"])]
    recaught = [r for r in fell if r["swingup.recatch_s"] <= 5.0]
    return len(items), len(good), len(fell), len(recaught)


def test_box_corners_subset_meets_the_measured_rates():
    """The corners are the box's hardest rigs: measured 64 of 64 caught and
    64 of the 64 pushes past the fall-back bound re-caught within 5 s (the
    torque law of 2026-12-22, third pass; the PFL law before it: 58 of 64
    and 52 of 53; the map of all 1,512 rigs: docs/swing-up.md); held to at
    least those, so that a change of the law that loses a catch or a
    re-catch shows (the runs are seeded, no timing)."""
    n, good, fell, recaught = box_subset()
    assert n == 64
    assert good >= 64, good
    assert fell >= 32, fell  # the push does take the pendulum past the bound
    assert recaught >= 64, (fell, recaught)


def test_a_fall_the_run_ended_on_is_censored_not_a_failed_recatch():
    """The map's table (tools/swingup_box.py): a push's fall with less than
    5 s of the run left and no re-catch by its end was not watched for its
    5 s: it is counted apart, not as a re-catch that failed; one that was
    watched and not re-caught (or re-caught late) is a failure."""
    nan = "nan"
    row = {"swingup.push_fell_t_s": "2.0", "swingup.recatch_s": nan}
    assert swingup_box.censored(row, 6.5)  # 4.5 s watched, not caught again
    assert not swingup_box.censored(row, 7.0)  # its 5 s watched: a failure
    assert not swingup_box.censored({**row, "swingup.recatch_s": "0.7"}, 6.5)
    assert not swingup_box.censored({"swingup.push_fell_t_s": "1.2", "swingup.recatch_s": nan}, 6.5)
