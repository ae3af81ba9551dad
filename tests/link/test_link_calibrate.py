"""`furuta-rt hw calibrate` through the serial link, against the emulated
device wired differently from what the config believes: each reversal and
the counts per revolution found (a test hand turns the device's joints when
prompted), the torque sign from a pulse that always ends at zero drive (the
device's own output), a board whose counts disagree with its report
refused, and the snippet's backend.link values making the rig work."""

from __future__ import annotations

import math

import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.hw import calibrate, link

EMU = CONFIGS / "rig" / "link-emulated.yaml"
TICKS = ["backend.link.emulated.time_base=ticks"]


@pytest.fixture
def devices(monkeypatch):
    """Every emulated device calibration starts, with its last status
    before it stopped (the device's own word on its drive at the end)."""
    made = []

    class Recorded(link.EmulatedDevice):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self.final = None
            made.append(self)

        def stop(self):
            if self.final is None and self.alive():
                self.final = self.status()
            super().stop()

    monkeypatch.setattr(link, "EmulatedDevice", Recorded)
    return made


class Hand:
    """The user: turns the emulated device's joints when asked."""

    def __init__(self, devices, arm_turns=1.0, pend_turns=1.0):
        self.devices = devices
        self.steps = []
        self.turns = {"arm_turn": (arm_turns, 0.0), "pendulum_turn": (0.0, pend_turns)}
        self.arm_turns = arm_turns

    def __call__(self, step, message):
        self.steps.append(step)
        d = self.devices[-1]
        if step in self.turns:
            a, p = self.turns[step]  # counter-clockwise arm, clockwise pendulum (Fig. 1)
            d.turn(2 * math.pi * a, 2 * math.pi * p)
        if step == "arm_back":  # the board's arm limit counts from its boot
            d.turn(-2 * math.pi * self.arm_turns, 0.0)
        if step == "pulse":
            st = d.status()
            assert st["output"] == 0.0 and st["enable"] == 0


def run(devices, *sets, hand=None):
    cfg = config.load_config(EMU, [*TICKS, *sets])
    msgs = []
    res = calibrate.run(cfg, prompt=msgs.append, wait=hand or Hand(devices))
    final = devices[-1].final
    assert final["output"] == 0.0 and final["enable"] == 0  # zero drive at the end
    assert final["state_name"] == "IDLE" and final["n_watchdog"] == 0
    return res


def test_correct_wiring_is_found_as_is(devices):
    hand = Hand(devices)
    res = run(devices, hand=hand)
    assert res.encoder_signs == [1, 1] and res.torque_sign == 1
    assert res.counts_per_rev == [4096.0, 4096.0] and res.section == "link"
    assert res.pendulum_at_start == "hanging" and abs(res.hanging_offset_rad) < 0.01
    assert hand.steps == ["rest", "arm_turn", "pendulum_turn", "hanging", "arm_back", "pulse"]
    assert 0 < abs(res.arm_response_rad) < 0.5  # 0.2 x the board's 2 N·m clamp, not cut


@pytest.mark.parametrize(
    "arm,pend,motor",
    [(True, False, False), (False, True, False), (False, False, True), (True, True, True)],
)
def test_each_reversal_and_another_resolution_are_found(devices, arm, pend, motor):
    res = run(
        devices,
        "backend.link.emulated.counts_per_rev=2000",
        f"backend.link.emulated.arm_encoder_reversed={str(arm).lower()}",
        f"backend.link.emulated.pendulum_encoder_reversed={str(pend).lower()}",
        f"backend.link.emulated.motor_reversed={str(motor).lower()}",
    )
    assert res.encoder_signs == [-1 if arm else 1, -1 if pend else 1]
    assert res.torque_sign == (-1 if motor else 1)
    assert res.counts_per_rev == [2000.0, 2000.0]
    assert res.counts_measured == [2000 * (-1 if arm else 1), 2000 * (-1 if pend else 1)]


def test_a_hand_turn_off_its_mark_takes_the_boards_counts(devices):
    res = run(devices, "backend.link.emulated.counts_per_rev=1000", hand=Hand(devices, 1.01))
    assert res.counts_per_rev == [1000.0, 1000.0] and res.counts_measured[0] == 1010
    assert any("taken as 1000 (the board's own figure)" in n for n in res.notes)


def test_a_board_whose_counts_disagree_with_its_report_is_refused(devices):
    """A firmware built for a 4096-count encoder on a 1024-count one: the
    turn disagrees with the handshake; refused before any torque."""
    hand = Hand(devices)
    cfg = config.load_config(EMU, [*TICKS, "backend.link.emulated.encoder_counts_per_rev=1024"])
    with pytest.raises(calibrate.CalibrationError, match="counted 1024 .* board reports 4096"):
        calibrate.run(cfg, prompt=print, wait=hand)
    assert "pulse" not in hand.steps
    final = devices[-1].final
    assert final["output"] == 0.0 and final["enable"] == 0 and final["n_refused"] == 0


def test_the_snippet_makes_the_rig_work(devices):
    """The backend.link values, merged into the config, give q that follows
    the emulated plant and a positive torque that turns the arm
    counter-clockwise."""
    wiring = [
        "backend.link.emulated.counts_per_rev=2000",
        "backend.link.emulated.arm_encoder_reversed=true",
        "backend.link.emulated.motor_reversed=true",
    ]
    res = run(devices, *wiring)
    snip = yaml.safe_load(calibrate.snippet(res))["backend"]["link"]
    assert snip == {
        "encoder_signs": [-1, 1],
        "counts_per_rev": [2000, 2000],
        "pendulum_at_start": "hanging",
        "torque_sign": -1,
    }
    sets = [f"backend.link.{k}={v}" for k, v in snip.items()]
    cfg = config.load_config(EMU, [*TICKS, *wiring, *sets, "controller.kind=armpd"])
    cfg = config.replace(cfg, {"plant.initial_state.q2_rad": math.pi})
    be = link.open_backend(cfg)
    try:
        d = devices[-1]
        d.turn(0.5, -0.2)
        be.write(0.0)
        q, _ = be.read()
        assert q[0] == pytest.approx(0.5, abs=2e-3)  # the arm encoder's reversal undone
        assert q[1] == pytest.approx(math.pi - 0.2, abs=4e-3)
        for _ in range(50):
            be.write(0.2)
            be.read()
        assert d.status()["x"][2] > 0  # the motor's reversal undone
    finally:
        be.close()


def test_cli_on_the_emulated_device_writes_the_link_snippet(devices, monkeypatch, tmp_path):
    from furuta_rt.cli import main

    hand = Hand(devices)
    monkeypatch.setattr("click.prompt", lambda m, **kw: hand(_step(m), m))
    out = tmp_path / "wiring.yaml"
    args = ["hw", "calibrate", "--config", str(EMU), "--out", str(out)]
    res = CliRunner().invoke(main, [*args, "--set", TICKS[0], "--set", "backend.link.emulated"
                                    ".pendulum_encoder_reversed=true"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "zero output, amplifier enable off" in res.output
    snip = yaml.safe_load(out.read_text())["backend"]["link"]
    assert snip["encoder_signs"] == [1, -1] and snip["torque_sign"] == 1
    assert devices[-1].final["enable"] == 0


def _step(message):
    for key, step in (
        ("Turn the arm by hand", "arm_turn"),
        ("Turn the pendulum", "pendulum_turn"),
        ("turn the arm back", "arm_back"),
        ("apply", "pulse"),
        ("hang at rest again", "hanging"),
    ):
        if key in message:
            return step
    return "rest"


def test_a_travel_beyond_the_boards_arm_limit_is_refused(devices):
    with pytest.raises(calibrate.CalibrationError, match="max_travel_rad 3.2 is not below"):
        run(devices, "calibrate.max_travel_rad=3.2")


def test_gain_off_by_a_factor_shows_in_the_arms_answer(devices):
    full = run(devices)
    half = run(devices, "backend.link.emulated.amp_gain_factor=0.5")
    r_full = abs(full.arm_response_rad) / full.predicted_response_rad
    r_half = abs(half.arm_response_rad) / half.predicted_response_rad
    assert r_full == pytest.approx(1.0, abs=0.15)
    assert 0.25 < r_half < 0.7 * r_full


@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP", "SIGUSR1"])
def test_a_stop_signal_mid_pulse_leaves_zero_drive(devices, monkeypatch, tmp_path, name):
    """The signal comes at the pulse's 50th command (deterministic: the
    device's plant steps per command): the safe stop of safestop, exit
    128 + the signal, no snippet, the device's drive off."""
    import os
    import signal

    from furuta_rt.cli import main
    from furuta_rt.hw import link_cal

    seen = []
    drive = link_cal.LinkRig.drive

    def drive_then_signal(self, tau):
        c = drive(self, tau)
        if tau != 0.0 and len(seen) < 50:
            seen.append(devices[-1].status()["output"])
            if len(seen) == 50:
                os.kill(os.getpid(), getattr(signal, name))
        return c

    monkeypatch.setattr(link_cal.LinkRig, "drive", drive_then_signal)
    hand = Hand(devices)
    monkeypatch.setattr("click.prompt", lambda m, **kw: hand(_step(m), m))
    out = tmp_path / "wiring.yaml"
    sets = [*TICKS, "calibrate.pulse_s=1", "calibrate.pulse_fraction=0.01",
            "calibrate.max_travel_rad=1.0"]  # fmt: skip
    res = CliRunner().invoke(
        main,
        ["hw", "calibrate", "--config", str(EMU), "--out", str(out),
         *[a for s in sets for a in ("--set", s)]],
    )  # fmt: skip
    assert len(seen) == 50 and seen[-1] != 0.0, res.output  # mid-pulse, the device driving
    assert res.exit_code == 128 + getattr(signal, name), res.output
    assert f"stopped by {name}" in res.output and not out.exists()
    final = devices[-1].final
    assert final["output"] == 0.0 and final["enable"] == 0
