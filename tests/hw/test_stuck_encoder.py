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


def longest_hold_while_the_arm_moves(r: np.ndarray) -> int:
    """Ticks, the longest stretch the pendulum's count held while the arm's moved."""
    held = np.diff(r["q2_m"]) == 0
    edges = np.flatnonzero(np.diff(np.r_[0, held.astype(int), 0]))
    best = 0
    for a, b in zip(edges[::2], edges[1::2]):
        if np.any(np.diff(r["q1_m"][a : b + 1]) != 0):
            best = max(best, int(b - a))
    return best


def test_a_long_hold_near_upright_while_tracking_never_trips():
    """pid-slow at 1000 counts/rev with the Kalman estimate (test_kalman.py's
    seven noise levels) holds the pendulum in one count for over 0.3 s while
    the arm tracks: the model near upright is unstable, and an open-loop
    prediction of it from a held reading grows without bound (it tripped
    encoder_stuck after a 0.4 s hold, 13.3 s into the run at noise 1 - 1e-5,
    on a Xeon), so the prediction starts afresh every 0.3 s of a hold
    (csrc/loop.c, STUCK_HORIZON_S); a stuck counter while tracking is still
    found within 0.25 s (above)."""
    q0 = config.validate({}).velocity.kalman.plant_process_noise[0]
    longest = 0
    for noise in (1.0, 1 + 1e-6, 1 - 1e-6, 1 + 1e-5, 1 - 1e-5, 1 + 1e-4, 1 - 1e-4):
        q = q0 * noise
        cfg = config.load_config(
            CONFIGS / "paper" / "pid-slow.yaml",
            [
                "plant.counts_per_rev=1000",
                "velocity.method=kalman",
                "velocity.kalman.model=plant",
                "velocity.kalman.position=measured",
                f"velocity.kalman.plant_process_noise=[{q!r}, {q!r}]",
            ],
        )
        assert cfg.safety.encoder_stuck_rad == 0.15
        res = experiment.free_run(cfg)
        assert res.state == "COMPLETED", (noise, res.trip_cause)
        longest = max(longest, longest_hold_while_the_arm_moves(res.records))
    assert longest > 300  # ticks: some hold outlasted the horizon


def test_a_healthy_pendulum_held_off_upright_while_the_arm_creeps_never_trips():
    """The swing-up map's commonest false trip (docs/swing-up.md): a rig at a
    corner of the +-15 % box with the controller's model its own, the
    filtered estimate, swing-up, catch and push; 2.4 s in, tau_fl holds the
    pendulum in one count at 0.157 rad for 0.25 s while the arm creeps.  The
    check took the arm's Coulomb level off every torque though the model has
    the arm's friction at its speed already, a bias of about 3 rad/s^2 on the
    pendulum's prediction, and tripped encoder_stuck."""
    from furuta_rt.config import THETA_PAPER

    corner = (0.85, 0.85, 1.15, 0.85, 0.85, 0.85, 0.85, 0.85, 0.85)
    theta = [t * f for t, f in zip(THETA_PAPER, corner)]
    sets = [
        "arming.mode=swing_up",
        "plant.counts_per_rev=1000",
        "plant.substeps=5",
        "velocity.method=filtered",
        "velocity.cutoff_hz=50.0",
        "swing_up.tau_max_nm=2.0",
        "swing_up.timeout_s=10.0",
        "safety.on_q2_limit=swing_up",
        "experiment.duration_s=4",
        "experiment.window_s=[0.0,4.0]",
        "plant.push.after_catch_s=1.0",
        "plant.push.tau_nm=0.4",
        "plant.push.duration_s=0.1",
        "safety.q2_limit_rad=0.5",
        "plant.initial_state.q1_rad=-0.06522952246750235",
        "plant.initial_state.q2_rad=3.1741641664842906",
    ]
    for i, t in enumerate(theta, 1):
        sets += [f"model.theta{i}={t!r}", f"plant.model.theta{i}={t!r}"]
    res = experiment.free_run(config.load_config(CONFIGS / "paper" / "fl-fast.yaml", sets))
    assert res.trip_cause == "none", res.trip_cause
    assert longest_hold_while_the_arm_moves(res.records) > 200  # the hold is there
