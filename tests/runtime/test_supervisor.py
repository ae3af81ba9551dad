"""The supervisor in-process on the sim backend: the catch window, t = 0 at
engagement, the smooth start, the heartbeat trip when Python stalls."""

from __future__ import annotations

import time

import numpy as np
import pytest

from furuta_rt import config
from furuta_rt.core import lib
from furuta_rt.runtime.supervisor import State, Supervisor, SupervisorError

pytestmark = [pytest.mark.rt]


def make(**over):
    raw = {
        "loop": {"require_realtime": False, "ring_capacity": 16384},
        "safety": {"max_consecutive_overruns": 0, "heartbeat_timeout_s": 0.3},
        "arming": {"catch_hold_s": 0.1},
    }
    for k, v in over.items():
        raw.setdefault(k, {}).update(v)
    sup = Supervisor(config.validate(raw), keep_records=True)
    sup.start()
    return sup


def spin(sup, seconds, until=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sup.cycle()
        if until is not None and sup.state == until:
            return True
        time.sleep(0.01)
    return False


def wait_for(cond, seconds=10.0):
    end = time.monotonic() + seconds
    while not cond():
        assert time.monotonic() < end
        time.sleep(0.005)


@pytest.fixture
def sup_factory():
    made = []

    def f(**over):
        s = make(**over)
        made.append(s)
        return s

    yield f
    for s in made:
        s.stop()


def test_arms_only_inside_the_catch_window(sup_factory):
    sup = sup_factory()
    sup.loop.backend.state = [0.0, 0.2, 0.0, 0.0]  # 0.2 rad off upright: outside
    spin(sup, 0.05)
    sup.arm()
    assert not spin(sup, 0.6, until=State.ENGAGED)
    assert sup.state == State.ARMED and sup.loop.state == "IDLE"
    assert (sup.records()["tau"] == 0).all()  # nothing moved while waiting
    sup.loop.backend.state = [0.0, 0.0, 0.0, 0.0]
    assert spin(sup, 3.0, until=State.ENGAGED)
    spin(sup, 0.2)
    r = sup.records()
    engaged = r[r["state"] == lib.FR_STATE_ENGAGED]
    # t = 0 is the tick where control engaged, which came after the window
    # had held for catch_hold_s
    assert engaged["t"][0] == 0.0
    first = int(np.nonzero(r["state"] == lib.FR_STATE_ENGAGED)[0][0])
    before = r[first - 100 : first]
    assert (np.abs(before["q2_m"]) <= 0.05).all() and (before["tau"] == 0).all()


def test_arm_timeout_returns_to_disarmed(sup_factory):
    sup = sup_factory(arming={"timeout_s": 0.3})
    sup.loop.backend.state = [0.0, 3.0, 0.0, 0.0]  # hanging
    sup.arm()
    spin(sup, 0.6)
    assert sup.state == State.DISARMED
    assert any(e["event"] == "arm_timeout" for e in sup.events)


def test_smooth_start_removes_the_kick(sup_factory):
    sup = sup_factory(reference={"ramp_s": 1.0, "omega_rad_s": 2.5})
    sup.arm()
    assert spin(sup, 3.0, until=State.ENGAGED)
    spin(sup, 0.3)
    r = sup.records()
    e = r[r["state"] == lib.FR_STATE_ENGAGED]
    assert e["qd1"][0] == 0.0 and e["dqd1"][0] == 0.0  # de1(0) = 0, not omega
    assert abs(e["tau"][0]) < 1e-9 and np.abs(e["tau"][:10]).max() < 0.01  # no step


def test_without_the_ramp_the_start_kicks(sup_factory):
    sup = sup_factory(reference={"omega_rad_s": 2.5})
    sup.arm()
    assert spin(sup, 3.0, until=State.ENGAGED)
    spin(sup, 0.3)
    e = sup.records()
    e = e[e["state"] == lib.FR_STATE_ENGAGED]
    assert e["dqd1"][0] == pytest.approx(2.5) and abs(e["tau"][0]) > 0.1  # a step at t = 0


def test_a_stalled_supervisor_trips_the_loop(sup_factory):
    sup = sup_factory()
    sup.arm()
    assert spin(sup, 3.0, until=State.ENGAGED)
    time.sleep(0.6)  # Python stalls: no heartbeat for longer than 0.3 s
    assert sup.loop.state == "TRIPPED" and sup.loop.trip_cause == "heartbeat"
    assert sup.loop.backend.last_tau == 0.0
    sup.cycle()
    assert sup.state == State.TRIPPED and sup.trip_cause == "heartbeat"


def test_runtime_set_rules(sup_factory):
    sup = sup_factory()
    sup.arm()
    assert spin(sup, 3.0, until=State.ENGAGED)
    with pytest.raises(SupervisorError, match="cannot change while the loop runs"):
        sup.set(["plant.substeps=3"])
    with pytest.raises(SupervisorError, match="disarm first"):
        sup.set(["controller.kind=pid"])
    with pytest.raises(config.ConfigError, match="controller.fl.kq"):
        sup.set(["controller.fl.kq=1"])
    from furuta_rt.engine.checks import ConfigErrors

    with pytest.raises(ConfigErrors, match="kappa2"):
        sup.set(["controller.fl.delta2=4"])  # validated in Python, never staged
    assert sup.set(["controller.fl.kp=2.5"]) == {"controller.fl.kp": 2.5}
    spin(sup, 0.1)
    assert any(e["event"] == "set" for e in sup.events)
    assert sup.cfg.controller.fl.kp == 2.5


def test_a_trip_in_the_engaging_tick_after_a_rearm_is_seen(sup_factory):
    """The arm rests beyond q1_limit (limits do not act while disarmed, and
    the catch window looks at q2 and the speeds only): control trips in the
    very tick it engages, and again after the re-arm from TRIPPED, where the
    C state stays TRIPPED throughout."""
    sup = sup_factory(safety={"q1_limit_rad": 1.0})
    sup.loop.backend.state = [1.5, 0.0, 0.0, 0.0]
    for n in (1, 2):
        sup.arm()
        assert spin(sup, 3.0, until=State.TRIPPED), sup.state
        assert sup.trip_cause == "q1_limit"
        trips = [e for e in sup.events if e["event"] == "trip"]
        assert len(trips) == n
        spin(sup, 0.05)
        assert sup.state == State.TRIPPED
    r = sup.records()
    hits = r[(r["flags"] & 8) != 0]
    assert len(hits) == 2 and ((hits["flags"] & 4) != 0).all() and (hits["tau"] == 0).all()


def test_trips_and_applied_sets_are_seen_when_the_ring_dropped_their_records(sup_factory):
    sup = sup_factory(loop={"ring_capacity": 64})
    sup.arm()
    assert spin(sup, 3.0, until=State.ENGAGED)
    time.sleep(0.1)  # no draining: the ring fills
    sup.set(["controller.fl.kp=2.5"])  # the record of the tick that takes it is dropped
    time.sleep(0.5)  # and the heartbeat trips the loop
    assert sup.ring.drops > 0
    sup.cycle()
    assert sup.state == State.TRIPPED and sup.trip_cause == "heartbeat"
    applied = [e for e in sup.events if e["event"] == "set"]
    assert len(applied) == 1 and applied[0]["applied_at_tick"] is None
    assert sup.set(["controller.fl.kp=3.0"])  # not stuck on "previous change not applied"


def test_a_failed_start_leaves_no_ring_and_zero_torque(monkeypatch):
    import os

    from furuta_rt.engine import logs
    from furuta_rt.runtime import dirs, supervisor

    def refuse(loop, cfg, warn):
        raise RuntimeError("SCHED_FIFO refused")

    monkeypatch.setattr(supervisor, "start_rt", refuse)
    raw = {"loop": {"require_realtime": False, "ring_capacity": 1024}}
    sup = Supervisor(config.validate(raw))
    with pytest.raises(RuntimeError, match="refused"):
        sup.start()
    assert not os.path.exists("/dev/shm" + dirs.ring_name(sup.cfg))
    assert sup.loop.backend.last_tau == 0.0
    run = logs.read_run(sup.log_path)  # the attempt is on record
    assert [e["event"] for e in run.events] == ["start_failed"]
    assert "refused" in run.events[0]["error"]


def test_between_the_catch_request_and_its_record(sup_factory):
    """Once armed, the C tick may engage at any tick, before a record shows it:
    the controller kind cannot change while ARMED, and status says "waiting
    for catch" only while the tick says it waits."""
    sup = sup_factory()
    sup.loop.backend.state = [0.0, 0.3, 0.0, 0.0]  # outside the window
    assert spin(sup, 0.05) is False and sup.status()["waiting_for"] is None
    sup.arm()
    with pytest.raises(SupervisorError, match="disarm first"):
        sup.set(["controller.kind=pid"])
    spin(sup, 0.1)
    st = sup.status()
    assert st["state"] == "ARMED" and st["waiting_for"] == "catch" and sup.loop.catch_waiting
    assert st["catch"]["in_window_ticks"] == 0 and st["catch"]["hold_ticks"] == 100
    assert sup.last["flags"] & lib.FR_RECF_CATCHING
    sup.disarm()
    spin(sup, 0.05)
    assert sup.status()["waiting_for"] is None and not sup.loop.catch_waiting
    assert not sup.last["flags"] & lib.FR_RECF_CATCHING


def test_the_arm_timeout_is_the_ticks_and_seen_when_its_record_is_dropped(sup_factory):
    sup = sup_factory(arming={"timeout_s": 0.05}, loop={"ring_capacity": 64})
    sup.loop.backend.state = [0.0, 3.0, 0.0, 0.0]  # hanging
    wait_for(lambda: sup.loop.ticks > 70)  # no draining: the ring (64) is full ...
    sup.arm()
    wait_for(lambda: sup.loop.catch_counts()[1] > 0)  # ... and drops the record that gave up
    assert not sup.loop.catch_waiting and sup.loop.catch_counts() == (1, 1, 1)
    sup.cycle()
    assert sup.ring.drops > 0 and sup.state == State.DISARMED
    (ev,) = [e for e in sup.events if e["event"] == "arm_timeout"]
    assert ev["tick"] is None  # from the counter, not a record


def test_a_timeout_of_the_request_before_a_rearm_does_not_end_the_new_one(sup_factory):
    sup = sup_factory(arming={"timeout_s": 1.0})
    sup.loop.backend.state = [0.0, 3.0, 0.0, 0.0]  # hanging
    sup.arm()
    wait_for(lambda: sup.loop.catch_counts()[1] == 1)  # gave up; its record not drained
    sup.disarm()
    sup.arm()  # request 2; the ring still holds request 1's timeout
    wait_for(lambda: sup.loop.catch_counts()[0] == 2)
    if sup.loop.catch_counts()[2] != 1:  # pragma: no cover - a stall of over 1 s
        pytest.skip("request 2 gave up too before the cycle could look")
    sup.cycle()
    assert sup.state == State.ARMED and sup.loop.catch_waiting
    assert not [e for e in sup.events if e["event"] == "arm_timeout"]
    assert sup.status()["waiting_for"] == "catch"
