"""The hand-lifted catch decided in the tick (arming.mode catch, csrc/catch.c),
on free-run (virtual) time: a hand scripted tick by tick through the sim
backend's hold, and the engaging tick, the count per tick and the timeout
against the independent numpy oracle (tests/oracle/npref_catch.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from oracle import npref, npref_catch

from furuta_rt import config, params
from furuta_rt.core import Loop, lib
from furuta_rt.hw import plant
from furuta_rt.hw.sim import SimBackend

T = 1e-3
CPR = 4000
CUTOFF_HZ = 20.0
WINDOW = {"catch_q2_rad": 0.05, "catch_speed_rad_s": 0.5, "catch_hold_s": 0.1}


def make(kind="fl", q2_0=3.0, heartbeat_s=0.0, **arming):
    raw = {
        "controller": {"kind": kind},
        "plant": {"counts_per_rev": CPR, "initial_state": {"q2_rad": q2_0}},
        "velocity": {"method": "filtered", "cutoff_hz": CUTOFF_HZ},
        "safety": {"heartbeat_timeout_s": heartbeat_s},
        "arming": {**WINDOW, **arming},
    }
    cfg = config.validate(raw)
    be = SimBackend(plant.plant_params(cfg), cfg.loop.period_s)
    return Loop(params.loop_params(cfg), params.safety_params(cfg), be), cfg


def lift(n_lift=500, settle=0.02, bump_at=None, bump_ticks=3, total=1500):
    """A hand's script, one held q2 per tick: hanging at 3.0 rad for 200
    ticks, lifted (a cosine profile) to `settle` rad over n_lift ticks, held
    there; a bump to 0.08 rad (outside) for bump_ticks from bump_at."""
    q2 = np.full(total, settle)
    q2[:200] = 3.0
    u = np.arange(n_lift) / n_lift
    q2[200 : 200 + n_lift] = settle + (3.0 - settle) * 0.5 * (1 + np.cos(math.pi * u))
    if bump_at is not None:
        q2[bump_at : bump_at + bump_ticks] = 0.08
    return q2


def drive(loop, script, request_tick):
    """The hand holds the arm at 0 and the pendulum at script[k] from tick
    k's write on, so tick k + 1 reads it; the request is posted before tick
    request_tick.  One tick per call: the records and the count after each."""
    recs, counts = [], []
    for k, q2 in enumerate(script):
        if k == request_tick:
            loop.arm_on_catch()
        loop.backend.hold(q1=0.0, q2=float(q2))
        recs.append(loop.run(1)[0][0])
        counts.append(loop.stats()["catch"]["count"])
    return np.array(recs), np.array(counts)


def oracle(script, q2_0, request_tick, hold_ticks, timeout_ticks=0, hanging=False):
    """The measured positions the script gives (tick 0 reads the initial
    state, tick k the hand's position of tick k - 1), the loop's speed
    estimates of them and the predicted outcome."""
    held = np.concatenate([[q2_0], script[:-1]])
    q_m = np.stack([np.zeros(len(held)), npref.quantize(held, CPR)], axis=1)
    dq = npref_catch.speeds(q_m, T, CUTOFF_HZ)
    b = WINDOW
    ok = npref_catch.inside(q_m[:, 1], dq, b["catch_q2_rad"], b["catch_speed_rad_s"], hanging)
    # no reading sits on a bound within rounding: the outcome is not luck
    off = np.abs(npref_catch.wrap(q_m[:, 1] - (math.pi if hanging else 0.0)))
    assert np.abs(off - b["catch_q2_rad"]).min() > 1e-9
    assert np.abs(np.abs(dq) - b["catch_speed_rad_s"]).min() > 1e-9
    return q_m, npref_catch.predict(ok, request_tick, hold_ticks, timeout_ticks)


HOLD = int(round(WINDOW["catch_hold_s"] / T))


def engaged_tick(recs):
    hit = np.nonzero(recs["flags"] & lib.FR_RECF_ENGAGED)[0]
    return int(recs["tick"][hit[0]]) if len(hit) else -1


def test_a_hand_lift_engages_on_the_tick_the_oracle_predicts():
    loop, _ = make()
    script = lift()
    recs, counts = drive(loop, script, request_tick=100)
    q_m, want = oracle(script, 3.0, 100, HOLD)
    np.testing.assert_array_equal(recs["q2_m"][: want.tick + 1], q_m[: want.tick + 1, 1])
    assert want.engaged and want.tick > 700  # the fast pass through the window did not count
    assert engaged_tick(recs) == want.tick
    r = recs[: want.tick]
    assert (r["state"] == lib.FR_STATE_IDLE).all() and (r["tau"] == 0).all()
    # every tick from the request to the catch waited, and said so
    waiting = (r["flags"] & lib.FR_RECF_CATCHING) != 0
    assert not waiting[:100].any() and waiting[100:].all()
    e = recs[want.tick]
    assert e["state"] == lib.FR_STATE_ENGAGED and e["t"] == 0.0 and e["tau"] != 0.0
    assert not e["flags"] & lib.FR_RECF_CATCHING
    # the count after each tick, the request's first tick on
    np.testing.assert_array_equal(counts[100 : want.tick + 1], want.counts)
    st = loop.stats()["catch"]
    assert st["requests"] == 1 and st["waiting"] == 0 and not loop.catch_waiting
    assert st["window_ticks"] == int((want.counts > 0).sum()) + 1  # the engaging tick too


def test_leaving_the_window_sets_the_count_back():
    plain = oracle(lift(), 3.0, 100, HOLD)[1]
    bump_at = plain.tick - 20  # the hold almost made: out for 3 ticks
    loop, _ = make()
    script = lift(bump_at=bump_at)
    recs, counts = drive(loop, script, request_tick=100)
    _, want = oracle(script, 3.0, 100, HOLD)
    assert want.tick > plain.tick + 3  # the count started again after the bump
    assert engaged_tick(recs) == want.tick
    np.testing.assert_array_equal(counts[100 : want.tick + 1], want.counts)
    assert counts[bump_at + 1] == 0  # the tick that read the bump


def test_the_timeout_gives_up_in_the_tick_and_a_catch_on_its_last_tick_engages():
    # hanging for ever: the request gives up after timeout_s, in the tick
    loop, _ = make(timeout_s=0.3)
    recs, _ = drive(loop, np.full(600, 3.0), request_tick=50)
    _, want = oracle(np.full(600, 3.0), 3.0, 50, HOLD, timeout_ticks=300)
    gave_up = np.nonzero(recs["flags"] & lib.FR_RECF_CATCH_TIMEOUT)[0]
    assert not want.engaged and gave_up.tolist() == [want.tick] == [50 + 300 - 1]
    assert engaged_tick(recs) == -1 and (recs["tau"] == 0).all()
    assert not (recs["flags"][want.tick :] & lib.FR_RECF_CATCHING).any()
    assert loop.catch_counts() == (1, 1, 1) and not loop.catch_waiting
    # a lift whose hold completes on the last tick the request looks at
    script = lift()
    plain = oracle(script, 3.0, 100, HOLD)[1]
    timeout_s = (plain.tick - 100 + 1) * T
    loop, cfg = make(timeout_s=timeout_s)
    lp = params.loop_params(cfg)  # owns the struct: keep it while reading it
    ticks = lp.arming.timeout_ticks
    recs, _ = drive(loop, script, request_tick=100)
    _, want = oracle(script, 3.0, 100, HOLD, timeout_ticks=ticks)
    assert want.engaged and want.tick == 100 + ticks - 1
    assert engaged_tick(recs) == want.tick and loop.catch_counts() == (1, 0, 0)


def test_a_hanging_kind_catches_around_pi():
    """arm PD (a hanging kind): the window is |q2 - pi| wrapped; the hand
    lowers the pendulum from 2.5 rad to hang still at pi."""
    script = np.full(800, math.pi)
    script[:300] = 2.5 + (math.pi - 2.5) * np.arange(300) / 300
    loop, _ = make(kind="armpd", q2_0=2.5)
    recs, counts = drive(loop, script, request_tick=10)
    _, want = oracle(script, 2.5, 10, HOLD, hanging=True)
    assert want.engaged and engaged_tick(recs) == want.tick
    np.testing.assert_array_equal(counts[10 : want.tick + 1], want.counts)


@pytest.mark.parametrize("req", ["disarm", "trip", "arm"])
def test_another_request_ends_the_wait(req):
    loop, _ = make(q2_0=0.3)  # upright-ish, outside the window: waits
    loop.arm_on_catch()
    loop.run(5)
    assert loop.catch_waiting
    getattr(loop, req)()
    r = loop.run(5)[0]
    assert not loop.catch_waiting and not (r["flags"] & lib.FR_RECF_CATCHING).any()
    assert loop.state == {"disarm": "IDLE", "trip": "TRIPPED", "arm": "ENGAGED"}[req]


def test_a_catch_request_while_engaged_is_ignored():
    loop, _ = make(q2_0=0.0)
    loop.arm()
    loop.run(3)
    loop.arm_on_catch()
    r = loop.run(200)[0]
    assert (r["state"] == lib.FR_STATE_ENGAGED).all() and not loop.catch_waiting
    assert int((r["flags"] & lib.FR_RECF_ENGAGED != 0).sum()) == 0  # no re-engagement


def test_a_stalled_supervisor_gets_no_engagement():
    """Upright at rest from the start: with a heartbeat overdue the window
    does not count; fed every tick, the hold is made on the first ticks."""
    loop, _ = make(q2_0=0.0, heartbeat_s=0.05)
    loop.arm_on_catch()
    r = loop.run(400)[0]  # no heartbeat after the first 50 ticks
    assert engaged_tick(r) == -1 and loop.catch_waiting
    assert loop.stats()["catch"]["count"] == 0
    for _ in range(HOLD):
        loop.heartbeat()
        loop.run(1)
    # the heartbeat is seen a tick late: the first fed tick still counts as overdue
    assert loop.catch_waiting and loop.stats()["catch"]["count"] == HOLD - 1
    loop.heartbeat()
    r = loop.run(1)[0]
    assert r["flags"][0] & lib.FR_RECF_ENGAGED and loop.state == "ENGAGED"


def test_of_disarm_and_a_catch_request_before_one_tick_the_last_counts():
    loop, _ = make(q2_0=0.3)
    loop.arm_on_catch()
    loop.run(3)
    loop.disarm()
    loop.arm_on_catch()  # a quick re-arm: not lost to the disarm
    loop.run(1)
    assert loop.catch_waiting and loop.catch_counts()[0] == 2
    loop.arm_on_catch()
    loop.disarm()  # a quick cancel
    loop.run(1)
    assert not loop.catch_waiting and loop.state == "IDLE"
