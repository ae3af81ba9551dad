"""A stuck encoder is detected and named (issue #10, item 5): the C tick
integrates what the model says each joint does under the applied torque
since the joint's counter last moved; a counter that holds still while that
prediction grows past ``safety.encoder_stuck_rad`` trips ``encoder_stuck``.

Through the simulated board on its deterministic "ticks" clock (the
hardware path), with a counter stuck by fault injection, while tracking the
paper's fast sine; and on the sim backend at 1000 counts/rev, regulation at
a constant reference for a minute, free of false trips."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS

from furuta_rt import config, params
from furuta_rt.core import Loop, lib
from furuta_rt.engine import experiment
from furuta_rt.hw import s626, simboard

SIMCFG = CONFIGS / "rig" / "s626-simulated.yaml"
# the paper's fast tau_fl tracking (omega 2.5 rad/s) on the board's ticks clock;
# the older, coarser check (encoder_stale) off, as it is by default
TICKS = (
    "backend.simulated.time_base=ticks",
    "safety.heartbeat_timeout_s=0",
    "safety.encoder_stale_s=0",
    "safety.q2_limit_rad=0.75",
)


def board_loop(*sets: str) -> tuple[Loop, simboard.SimBoard]:
    cfg = config.load_config(SIMCFG, [*TICKS, *sets])
    s626.prepare_simulated(cfg, reset=True)
    be = s626.S626Backend(s626.s626_params(cfg))
    return (
        Loop(params.loop_params(cfg), params.safety_params(cfg), be),
        simboard.SimBoard(simboard.state_path_for("/dev/comedi0")),
    )


def run_stuck(channel: int, *sets: str) -> tuple[Loop, np.ndarray]:
    loop, b = board_loop(*sets)
    loop.arm()
    r = loop.stepped(3000)  # 3 s of tracking: the arm swings 1 rad, the pendulum answers
    assert loop.state == "ENGAGED" and np.ptp(r["q2_m"][-1000:]) > 0
    b.inject_counter_stuck(channel)
    return loop, loop.stepped(3000)


@pytest.mark.parametrize("channel, joint", [(1, "pendulum"), (0, "arm")])
@pytest.mark.parametrize(
    "estimator",
    [(), ("velocity.method=filtered",), ("velocity.kalman.model=acceleration",)],
    ids=["rig-kalman-plant", "filtered", "kalman-acceleration"],
)
def test_a_stuck_counter_while_tracking_trips_encoder_stuck_at_once(channel, joint, estimator):
    loop, r = run_stuck(channel, *estimator)
    assert loop.state == "TRIPPED" and loop.trip_cause == "encoder_stuck", joint
    first = int(np.argmax(r["flags"] & lib.FR_RECF_TRIPPED))
    assert r["trip_cause"][first] == lib.FR_TRIP_STUCK
    # named within 0.25 s of the fault (the runaway took 0.39 s to trip
    # q1_limit; with the rig config's Kalman plant model the stuck pendulum is
    # named after 0.22 s, as its estimate keeps predicting the motion: 0.11 s
    # with the 50 Hz filter), and well before the same fault without the check
    # trips on a limit; torque zero from then on
    assert first < 250, first
    off, r_off = run_stuck(channel, *estimator, "safety.encoder_stuck_rad=0")
    if off.state == "TRIPPED":
        assert first < 0.5 * int(np.argmax(r_off["flags"] & lib.FR_RECF_TRIPPED))
    assert (r["tau"][first:] == 0).all()
    # before it, the clamp never held for long (the issue: -10 N·m for 0.39 s)
    assert (r["flags"][:first] & lib.FR_RECF_CLAMPED).sum() < 50


def test_without_the_check_the_stuck_pendulum_is_found_late_and_misnamed():
    """What the check replaces: the same fault with it off trips much later,
    on a limit the runaway reaches, or not at all."""
    loop, r = run_stuck(1, "safety.encoder_stuck_rad=0")
    if loop.state == "TRIPPED":
        first = int(np.argmax(r["flags"] & lib.FR_RECF_TRIPPED))
        assert loop.trip_cause != "encoder_stuck" and first > 200
    else:
        assert loop.state == "ENGAGED"


@pytest.mark.parametrize("paper", ["fl-slow", "pid-slow", "ot-slow", "pid-fast"])
@pytest.mark.parametrize("q2_0", [0.04, -0.02])
def test_regulation_at_a_constant_reference_never_trips(paper, q2_0):
    """A well-balanced pendulum at a constant reference stays within a count
    for long stretches (why encoder_stale is off by default): one minute at
    1000 counts/rev from a disturbed start, no trip of any kind."""
    cfg = config.load_config(
        CONFIGS / "paper" / f"{paper}.yaml",
        [
            "reference.shape=constant",
            "plant.counts_per_rev=1000",
            f"plant.initial_state.q2_rad={q2_0}",
            "plant.initial_state.q1_rad=0.3",
            "experiment.duration_s=60",
            "experiment.window_s=[1, 60]",
        ],
    )
    assert cfg.safety.encoder_stuck_rad == 0.15  # the default is on
    res = experiment.free_run(cfg)
    assert res.state == "COMPLETED", res.trip_cause
    # the counter really stood still for long stretches meanwhile
    q2 = res.records["q2_m"]
    edges = np.flatnonzero(np.diff(np.r_[0, (np.diff(q2) == 0).astype(int), 0]))
    longest = (edges[1::2] - edges[::2]).max()
    assert longest > 100  # > 0.1 s without a count


@pytest.mark.parametrize("paper", ["fl-fast", "pid-fast", "ot-fast"])
def test_tracking_the_paper_experiments_never_trips(paper):
    res = experiment.free_run(config.load_config(CONFIGS / "paper" / f"{paper}.yaml", []))
    assert res.state == "COMPLETED", res.trip_cause


@pytest.mark.parametrize("q2_0", [3.145, 3.1400, 3.10])
@pytest.mark.parametrize(
    "estimator", ["velocity.method=difference", "velocity.method=kalman"], ids=["diff", "kalman"]
)
def test_a_pendulum_resting_at_the_bottom_never_trips(q2_0, estimator):
    """A hanging-pendulum kind engaged with the pendulum at rest at the
    bottom (read a fraction of a count off pi, its counter standing still for
    many seconds, the arm's counter never moving): the stuck prediction swings
    the pendulum about the bottom and lets friction stop the arm, so no
    healthy counter trips (before, the held reading's pull and an arm speed
    nothing braked tripped encoder_stuck after 1.5-11 s)."""
    cfg = config.load_config_text(
        "",
        [
            "controller.kind=armpd",
            "reference.shape=constant",
            "plant.counts_per_rev=1000",
            f"plant.initial_state.q2_rad={q2_0}",
            estimator,
            "safety.q2_limit_rad=3.14159",
            "experiment.duration_s=40",
            "experiment.window_s=[1, 40]",
        ],
    )
    res = experiment.free_run(cfg)
    assert res.state == "COMPLETED", res.trip_cause
    q2 = res.records["q2_m"]
    assert (np.diff(q2[-20000:]) == 0).all()  # the last 20 s without a count
