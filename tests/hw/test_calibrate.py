"""`furuta-rt hw calibrate` on the simulated board wired differently from
what the config believes: each reversal and the counts per revolution are
found (a test drives the prompts: it turns the board's joints), the torque
sign from a pulse that is always followed by zero torque, and the snippet."""

from __future__ import annotations

import math

import pytest
import yaml
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.hw import calibrate, s626, simboard

SIMCFG = CONFIGS / "rig" / "s626-simulated.yaml"
UNCALIBRATED = [
    "backend.s626.encoder_signs=null",
    "backend.s626.counts_per_rev=null",
    "backend.s626.pendulum_at_start=null",
    "backend.s626.torque_sign=null",
]


def board() -> simboard.SimBoard:
    return simboard.SimBoard(simboard.state_path_for("/dev/comedi0"))


class Hand:
    """The user: turns the joints of the simulated board when asked."""

    def __init__(self, arm_turns: float = 1.0, pend_turns: float = 1.0) -> None:
        self.steps = []
        self.turns = {"arm_turn": (0, arm_turns), "pendulum_turn": (1, pend_turns)}

    def __call__(self, step: str, message: str) -> None:
        self.steps.append(step)
        if step in self.turns:
            j, n = self.turns[step]
            b = board()
            x = list(b.state().x)
            x[j] += 2 * math.pi * n  # counter-clockwise arm, clockwise pendulum (Fig. 1)
            b.set_plant_state(x)
        if step == "pulse":
            assert board().state().tau_nm == 0.0


def run(*sets: str, hand: Hand = None) -> calibrate.Result:
    cfg = config.load_config(SIMCFG, [*UNCALIBRATED, "backend.simulated.time_base=ticks", *sets])
    msgs = []
    res = calibrate.run(cfg, prompt=msgs.append, wait=hand or Hand())
    st = board().state()
    assert st.tau_nm == 0.0 and st.ao_code[0] == 8191  # never leaves torque on
    return res


def test_correct_wiring_is_found_as_is():
    res = run("backend.simulated.counts_per_rev=1000")
    assert res.encoder_signs == [1, 1] and res.torque_sign == 1
    assert res.counts_per_rev == [1000.0, 1000.0]
    assert res.pendulum_at_start == "hanging" and abs(res.hanging_offset_rad) < 0.01


@pytest.mark.parametrize(
    "arm,pend,motor",
    [(True, False, False), (False, True, False), (False, False, True), (True, True, True)],
)
def test_each_reversal_is_found(arm, pend, motor):
    res = run(
        "backend.simulated.counts_per_rev=2000",
        f"backend.simulated.arm_encoder_reversed={str(arm).lower()}",
        f"backend.simulated.pendulum_encoder_reversed={str(pend).lower()}",
        f"backend.simulated.motor_reversed={str(motor).lower()}",
    )
    assert res.encoder_signs == [-1 if arm else 1, -1 if pend else 1]
    assert res.torque_sign == (-1 if motor else 1)
    assert res.counts_per_rev == [2000.0, 2000.0]


def test_counts_per_rev_of_a_hand_turn_off_its_mark():
    res = run("backend.simulated.counts_per_rev=4096", hand=Hand(arm_turns=1.004))
    assert res.counts_per_rev == [4096.0, 4096.0]
    assert res.counts_measured[0] == pytest.approx(4096 * 1.004, abs=1)
    assert any("taken as 4096" in n for n in res.notes)


def test_gain_off_by_a_factor_shows_in_the_arms_answer():
    # 0.02 x 10 N·m: the arm moves about 0.1 rad, below calibrate.max_travel_rad
    full = run("backend.simulated.counts_per_rev=1000", "calibrate.pulse_fraction=0.02")
    half = run(
        "backend.simulated.counts_per_rev=1000",
        "backend.simulated.amp_gain_factor=0.5",
        "calibrate.pulse_fraction=0.02",
    )
    r_full = abs(full.arm_response_rad) / full.predicted_response_rad
    r_half = abs(half.arm_response_rad) / half.predicted_response_rad
    assert r_full == pytest.approx(1.0, abs=0.15)
    assert 0.25 < r_half < 0.7 * r_full  # half the torque (less after the Coulomb friction)


def test_calibrated_values_make_the_rig_work():
    """The snippet, merged into the config, gives q that follows the plant."""
    res = run(
        "backend.simulated.counts_per_rev=2000",
        "backend.simulated.arm_encoder_reversed=true",
        "backend.simulated.motor_reversed=true",
    )
    snip = yaml.safe_load(calibrate.snippet(res))["backend"]["s626"]
    assert snip == {
        "encoder_signs": [-1, 1],
        "counts_per_rev": [2000, 2000],
        "pendulum_at_start": "hanging",
        "torque_sign": -1,
    }
    sets = [f"backend.s626.{k}={v}" for k, v in snip.items()]
    cfg = config.load_config(
        SIMCFG,
        [
            *sets,
            "backend.simulated.time_base=ticks",
            "backend.simulated.counts_per_rev=2000",
            "backend.simulated.arm_encoder_reversed=true",
            "backend.simulated.motor_reversed=true",
        ],
    )
    be = s626.open_backend(cfg, reset_simulated=True)
    b = board()
    b.set_plant_state([0.5, math.pi - 0.2, 0.0, 0.0])
    q = be.read_positions()
    assert q[0] == pytest.approx(0.5, abs=2e-3)  # the arm encoder's reversal undone
    be.write(0.2)  # and a positive torque turns the arm counter-clockwise
    for _ in range(50):
        be.write(0.2)
    be.safe_off()
    assert b.state().x[2] > 0


def test_missing_amplifier_values_stop_before_any_torque():
    cfg = config.load_config(SIMCFG, [*UNCALIBRATED, "backend.s626.amp_gain_a_per_v=null"])
    with pytest.raises(calibrate.CalibrationError, match="amp_gain_a_per_v"):
        calibrate.run(cfg, prompt=print, wait=Hand())


def test_a_joint_that_does_not_count_is_named():
    with pytest.raises(calibrate.CalibrationError, match="pendulum encoder counted"):
        run(hand=Hand(pend_turns=0.0))
    assert board().state().tau_nm == 0.0


def test_cli_is_a_subcommand_of_hw_and_stops_cleanly(tmp_path):
    """Enter pressed at every prompt without turning anything: a clear stop,
    zero torque, no snippet written."""
    import subprocess
    import sys

    from conftest import ROOT

    out = tmp_path / "rig.yaml"
    args = [a for s in [*UNCALIBRATED, "backend.simulated.time_base=ticks"] for a in ("--set", s)]
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "hw",
            "calibrate",
            "--config",
            str(SIMCFG),
            *args,
            "--out",
            str(out),
        ],
        input="\n" * 6,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert proc.returncode == 1
    assert "calibration stopped (zero torque written)" in proc.stderr
    assert "arm encoder counted +0" in proc.stderr and not out.exists()
    assert board().state().tau_nm == 0.0


def test_torque_sign_flips_the_dac_code_and_is_a_rig_value():
    from furuta_rt.core import lib
    from furuta_rt.engine import checks as validate

    plus = s626.s626_params(config.load_config(SIMCFG))
    minus = s626.s626_params(config.load_config(SIMCFG, ["backend.s626.torque_sign=-1"]))
    for tau in (0.0, 0.7, -2.5, 12.0):
        assert lib.fr_s626_code(minus, tau) - 8191 == -(lib.fr_s626_code(plus, tau) - 8191)
    unset = config.load_config(SIMCFG, ["backend.s626.torque_sign=null"])
    found = [f for f in validate.findings(unset) if f.path == "backend.s626.torque_sign"]
    assert [f.level for f in found] == ["warning"] and "hw calibrate" in found[0].allowed
    with pytest.raises(config.ConfigError, match="torque_sign"):
        config.load_config(SIMCFG, ["backend.s626.torque_sign=2"])
