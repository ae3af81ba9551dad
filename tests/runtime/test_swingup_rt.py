"""Swing-up on the real-time thread: the supervisor's arming with
arming.mode swing_up (the switch is in the tick), the fall-back after a
push, the let-down on disarm, and one run on the simulated Sensoray board.
Timing trips are off (a shared VM)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.core import lib
from furuta_rt.hw import simboard
from furuta_rt.runtime.supervisor import State, Supervisor

RIG = [
    "plant.counts_per_rev=1000",
    "velocity.method=filtered",
    "arming.mode=swing_up",
    "loop.require_realtime=false",
    "loop.ring_capacity=65536",
    "safety.max_consecutive_overruns=0",
    "safety.heartbeat_timeout_s=0.5",
    f"plant.initial_state.q2_rad={math.pi - 0.05}",
]


def cfg_of(path, *extra):
    return config.load_config(path, [*RIG, *extra])


def spin(sup, seconds, until=None, every=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sup.cycle()
        if every:
            every()
        if until is not None and until(sup):
            return True
        time.sleep(0.005)
    return False


def events(sup, kind):
    return [e for e in sup.events if e["event"] == kind]


@pytest.fixture
def made():
    sups = []
    yield sups
    for s in sups:
        s.stop()


def test_run_swings_up_catches_in_the_tick_and_times_from_the_catch(made):
    cfg = cfg_of(
        CONFIGS / "paper" / "fl-fast.yaml", "experiment.duration_s=3", "experiment.window_s=[1, 3]"
    )
    sup = Supervisor(cfg, auto_arm=True, stop_after_s=3.0, keep_records=True)
    made.append(sup)
    sup.start()
    assert sup.state == State.ARMED and events(sup, "arm_requested")[0]["mode"] == "swing_up"
    assert spin(sup, 15, until=lambda s: s.state == State.ENGAGED)
    assert sup.status()["mode"] == "control" and sup.status()["catches"] == 1
    assert spin(sup, 10, until=lambda s: s.state == State.STOPPED)
    kinds = [e["event"] for e in sup.events]
    assert kinds.index("caught") < kinds.index("duration_reached") < kinds.index("stop")
    assert "trip" not in kinds
    r = sup.records()
    f = r["flags"]
    swing = (f & lib.FR_RECF_SWINGUP) != 0
    k = int(np.nonzero(f & lib.FR_RECF_CAUGHT)[0][0])
    assert swing[:k].any() and not swing[k:].any()
    assert f[k] & lib.FR_RECF_ENGAGED and r["t"][k] == 0.0 and np.all(r["t"][:k] == 0.0)
    assert events(sup, "caught")[0]["tick"] == int(r["tick"][k])
    # the experiment ran its duration from the catch
    armed = r[r["state"] == lib.FR_STATE_ENGAGED]
    assert armed["t"].max() >= 3.0 - 1e-9
    assert np.abs(r["q2_m"][k:][r["state"][k:] == lib.FR_STATE_ENGAGED]).max() < 0.5


def test_a_push_past_the_fall_back_bound_is_swung_up_and_caught_again(made):
    cfg = cfg_of(
        CONFIGS / "paper" / "fl-fast.yaml",
        "experiment.duration_s=20",
        "experiment.window_s=[1, 20]",
        "safety.on_q2_limit=swing_up",
        # the estimate the swing-up is made for (docs/swing-up.md): with it every push
        # phase of a free-run scan was caught again within 7 s; with the paper's
        # eq. (60) at 4000 counts/rev 4 of 15 were not within 25 s (docs/findings.md)
        "plant.counts_per_rev=1000",
        "velocity.method=filtered",
    )
    sup = Supervisor(cfg, auto_arm=True, stop_after_s=20.0, keep_records=True)
    made.append(sup)
    sup.start()  # 20 s: the push at 1 s, up to 7 s to catch it again, then tracking
    assert spin(sup, 15, until=lambda s: s.state == State.ENGAGED)
    spin(sup, 1.0)
    # what `furuta-rt sim push` asks for; the push is timed on the wall clock, so
    # a loaded VM that delays ticks weakens it: 0.2 s knocks it over either way
    sup.sim(disturb=[0.0, 0.4], for_s=0.2)
    fell_again = spin(
        sup, 15, until=lambda s: len(events(s, "fell")) and len(events(s, "caught")) >= 2
    )
    assert fell_again, (" ".join(e["event"] for e in sup.events), sup.trip_cause, sup.status())
    assert sup.status()["falls"] >= 1
    assert spin(sup, 30, until=lambda s: s.state == State.STOPPED)
    kinds = [e["event"] for e in sup.events]
    assert "trip" not in kinds and "duration_reached" in kinds
    assert kinds.index("sim_disturb") < kinds.index("fell")


def test_disarm_lets_the_pendulum_down_then_zero_torque(made):
    cfg = cfg_of(CONFIGS / "paper" / "fl-fast.yaml", "swing_up.let_down=true")
    sup = Supervisor(cfg, keep_records=True)  # the daemon's: arm, then disarm
    made.append(sup)
    sup.start()
    sup.arm()
    assert spin(sup, 15, until=lambda s: s.state == State.ENGAGED)
    spin(sup, 1.0)
    sup.disarm()
    assert sup.state == State.ENGAGED and events(sup, "let_down")
    assert spin(sup, 20, until=lambda s: s.state == State.DISARMED)
    assert events(sup, "let_down_done")
    spin(sup, 0.2)
    r = sup.records()
    k = int(np.nonzero(r["flags"] & lib.FR_RECF_RESTED)[0][0])
    assert np.all(r["tau"][k:] == 0.0) and abs(math.cos(r["q2_m"][k]) + 1) < 0.02
    assert sup.status()["mode"] == "idle"


def test_run_with_let_down_ends_at_rest_after_the_duration(made):
    cfg = cfg_of(
        CONFIGS / "paper" / "fl-fast.yaml",
        "experiment.duration_s=2",
        "experiment.window_s=[1, 2]",
        "swing_up.let_down=true",
    )
    sup = Supervisor(cfg, auto_arm=True, stop_after_s=2.0, keep_records=True)
    made.append(sup)
    sup.start()
    assert spin(sup, 40, until=lambda s: s.state == State.STOPPED)
    kinds = [e["event"] for e in sup.events]
    assert "trip" not in kinds
    order = [
        kinds.index(k) for k in ("caught", "duration_reached", "let_down", "let_down_done", "stop")
    ]
    assert order == sorted(order)
    r = sup.records()
    k = int(np.nonzero(r["flags"] & lib.FR_RECF_RESTED)[0][0])
    assert r["t"][k] >= 2.0 and np.all(r["tau"][k:] == 0.0)


def test_swing_up_on_the_simulated_board_in_real_time(made, tmp_path):
    try:
        simboard.library_path()
    except FileNotFoundError:
        pytest.skip("the simulated board is not built")
    cfg = config.load_config(
        CONFIGS / "rig" / "s626-simulated.yaml",
        [
            *RIG[:-1],
            "backend.s626.pendulum_at_start=hanging",
            "backend.simulated.start=hanging",
            "experiment.duration_s=3",
            "experiment.window_s=[1, 3]",
        ],
    )
    sup = Supervisor(cfg, auto_arm=True, stop_after_s=3.0, keep_records=True)
    made.append(sup)
    sup.start()
    assert spin(sup, 20, until=lambda s: s.state == State.ENGAGED)
    assert spin(sup, 10, until=lambda s: s.state == State.STOPPED)
    kinds = [e["event"] for e in sup.events]
    assert "caught" in kinds and "trip" not in kinds and "duration_reached" in kinds
    r = sup.records()
    sw = (r["flags"] & lib.FR_RECF_SWINGUP) != 0
    assert np.isnan(r["q1"]).all()  # hardware path: measured positions only
    assert np.abs(r["q1_m"][sw]).max() <= math.pi and np.abs(r["tau"][sw]).max() <= 2.0


def test_daemon_sim_push_falls_back_and_catches_again(tmp_path):
    """The daemon: `arm` swings up, `sim push` knocks the pendulum past the
    fall-back bound, it is swung up and caught again; status and the run
    log show each switch."""
    from daemonhelp import Daemon, Notify, latest_log, write_cfg

    d = Daemon(
        write_cfg(
            tmp_path,
            arming={"mode": "swing_up"},
            safety={"on_q2_limit": "swing_up"},
            swing_up={"fall_back_q2_rad": 0.5},
            velocity={"method": "filtered"},
            plant={"counts_per_rev": 1000, "initial_state": {"q2_rad": math.pi - 0.05}},
        ),
        Notify(tmp_path),
    )
    try:
        d.cli("arm")
        st = d.wait_state("ENGAGED", timeout=20)
        assert st["catches"] == 1 and st["mode"] == "control"
        time.sleep(1.0)
        d.cli("sim", "push", "--tau-pend", "0.6", "--seconds", "0.1")
        end = time.monotonic() + 20
        while time.monotonic() < end:
            st = d.status()
            if st["falls"] >= 1 and st["catches"] >= 2 and st["mode"] == "control":
                break
            time.sleep(0.1)
        assert st["falls"] >= 1 and st["catches"] >= 2, st
        assert st["state"] == "ENGAGED" and "mode control" in d.cli("status").stdout
        assert d.stop() == 0
    finally:
        d.kill()
    kinds = [e["event"] for e in latest_log().events]
    assert "trip" not in kinds
    assert (
        kinds.index("sim_disturb")
        < kinds.index("fell")
        < len(kinds) - 1 - kinds[::-1].index("caught")
    )
