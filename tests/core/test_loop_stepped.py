"""Deterministic tick tests in stepped mode: every trip cause, zero torque in
the tripping tick, the latch until re-arm, clamping, overrun accounting
against a virtual clock, parameters taken at a tick boundary."""

from __future__ import annotations

import math

import numpy as np
import pytest

from furuta_rt import config, params
from furuta_rt.core import Loop, lib
from furuta_rt.hw import plant
from furuta_rt.hw.sim import SimBackend

PERIOD_NS = 1_000_000


def make(kind="fl", safety=None, cpr=0, **sections):
    raw = {
        "controller": {"kind": kind},
        "plant": {"counts_per_rev": cpr},
        "safety": {"heartbeat_timeout_s": 0.0, **(safety or {})},
    }
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    cfg = config.validate(raw)
    be = SimBackend(plant.plant_params(cfg), cfg.loop.period_s)
    return Loop(params.loop_params(cfg), params.safety_params(cfg), be), cfg


def armed_loop(**kw):
    loop, cfg = make(**kw)
    loop.arm()
    loop.stepped(5)
    assert loop.state == "ENGAGED"
    return loop, cfg


def test_disarmed_loop_writes_zero_torque():
    loop, _ = make()
    r = loop.stepped(10)
    assert (r["tau"] == 0).all() and (r["state"] == lib.FR_STATE_IDLE).all()
    assert np.isnan(r["y"]).all()


def test_arm_engages_at_a_tick_boundary_with_t_zero():
    loop, _ = make()
    loop.stepped(3)
    loop.arm()
    r = loop.stepped(3)
    assert r["state"].tolist() == [1, 1, 1]
    assert r["t"].tolist() == [0.0, 0.001, 0.002]
    assert r["tick"].tolist() == [3, 4, 5]
    assert r["tau"][0] != 0.0


def _trip_and_check(loop, expected, ticks=1):
    r = loop.stepped(ticks)
    assert loop.state == "TRIPPED", (loop.state, r["trip_cause"])
    assert loop.trip_cause == expected
    trip_tick = np.argmax(r["state"] == lib.FR_STATE_TRIPPED)
    assert r["tau"][trip_tick] == 0.0  # zero torque in the tripping tick
    assert loop.backend.last_tau == 0.0
    return r


def test_trip_q2_limit():
    loop, _ = armed_loop(safety={"q2_limit_rad": 0.3, "jump_limit_rad": 0})
    x = loop.backend.state
    x[1] = 0.31
    loop.backend.state = x
    _trip_and_check(loop, "q2_limit")


def test_trip_q1_limit():
    loop, _ = armed_loop(safety={"q1_limit_rad": 1.0, "jump_limit_rad": 0})
    x = loop.backend.state
    x[0] = -1.01
    loop.backend.state = x
    _trip_and_check(loop, "q1_limit")


@pytest.mark.parametrize("joint, cause", [(0, "dq1_limit"), (1, "dq2_limit")])
def test_trip_speed_limits(joint, cause):
    # speeds are checked on the estimate: a 0.02 rad step in 1 ms is 20 rad/s
    loop, _ = armed_loop(
        safety={
            "dq1_limit_rad_s": 10,
            "dq2_limit_rad_s": 10,
            "jump_limit_rad": 0,
            "q2_limit_rad": 0.7,
        }
    )
    x = loop.backend.state
    x[joint] += 0.02
    loop.backend.state = x
    _trip_and_check(loop, cause)


def test_trip_encoder_jump():
    loop, _ = armed_loop(safety={"jump_limit_rad": 0.05, "q2_limit_rad": 0.7})
    x = loop.backend.state
    x[1] += 0.06
    loop.backend.state = x
    _trip_and_check(loop, "encoder_jump")


def test_trip_nonfinite_reading():
    loop, _ = armed_loop()
    x = loop.backend.state
    x[1] = math.nan
    loop.backend.state = x
    _trip_and_check(loop, "nonfinite")


def test_trip_nonfinite_torque():
    # tau_fl divides by g_z1 + g_z2 = (theta4 - theta3 cos q2)/det M, which is
    # exactly zero at q2 = 0 when theta3 = theta4: the torque is not finite
    loop, _ = make(model={"theta3": 0.0131, "theta4": 0.0131})
    loop.arm()
    r = loop.stepped(1)
    assert not np.isfinite(r["tau_cmd"][0])
    assert loop.trip_cause == "nonfinite" and r["tau"][0] == 0.0


def test_trip_backend_fault():
    loop, _ = armed_loop()
    lib.fr_sim_fail_reads(loop.backend.ptr, 1)
    _trip_and_check(loop, "backend")


def test_trip_external():
    loop, _ = armed_loop()
    loop.trip()
    _trip_and_check(loop, "external")


def test_trip_heartbeat_missing():
    loop, _ = make(safety={"heartbeat_timeout_s": 0.005})
    loop.arm()
    for _ in range(20):  # fed every tick: no trip
        loop.heartbeat()
        loop.stepped(1)
    assert loop.state == "ENGAGED"
    r = loop.stepped(10)
    assert loop.trip_cause == "heartbeat"
    first = int(np.argmax(r["state"] == lib.FR_STATE_TRIPPED))
    assert first == 5  # more than 5 ticks (5 ms) without a heartbeat
    assert r["tau"][first] == 0.0


def test_trip_consecutive_overruns():
    loop, _ = armed_loop(safety={"max_consecutive_overruns": 5})
    # two ticks that each woke 2.5 periods late: 2 + 2 = 4 missed, no trip
    loop.stepped(2, wake_late_ns=[int(2.5 * PERIOD_NS)] * 2)
    assert loop.state == "ENGAGED"
    loop.stepped(1)  # on time: the run of missed periods ends
    loop.stepped(2, wake_late_ns=[int(2.5 * PERIOD_NS)] * 2)
    assert loop.state == "ENGAGED"
    r = loop.stepped(1, wake_late_ns=[PERIOD_NS])  # 2 + 2 + 1 = 5 in a row
    assert loop.trip_cause == "overruns" and r["tau"][0] == 0.0


def test_overrun_accounting_against_a_virtual_clock():
    loop, _ = make(safety={"max_consecutive_overruns": 0})
    late = [0, 300_000, int(2.5 * PERIOD_NS), 0, PERIOD_NS, 0]
    comp = [1000, 2000, 3000, 4000, 5000, 6000]
    r = loop.stepped(6, wake_late_ns=late, compute_ns=comp)
    # a wake k periods late skips k periods (cyclictest): indices jump
    assert r["tick"].tolist() == [0, 1, 4, 5, 7, 8]
    assert r["overruns"].tolist() == [0, 0, 2, 2, 3, 3]
    assert r["wake_latency_ns"].tolist() == late
    st = loop.stats()
    assert st["overruns"] == 3 and st["late_ticks"] == 2 and st["ticks"] == 6
    assert st["wake_latency_ns"]["max"] == 2_500_000 and st["wake_latency_ns"]["min"] == 0
    assert st["compute_ns"]["mean"] == pytest.approx(3500)
    assert st["latency_hist_us"][300] == 1 and st["latency_hist_us"][999] == 2
    assert st["compute_hist_us"][1:7].tolist() == [1, 1, 1, 1, 1, 1]


def test_trip_latches_until_rearm():
    loop, _ = armed_loop(safety={"q2_limit_rad": 0.3, "jump_limit_rad": 0})
    x = loop.backend.state
    x[1], x[3] = 0.35, 0.0
    loop.backend.state = x
    loop.stepped(1)
    assert loop.state == "TRIPPED"
    loop.backend.state = [0.0, 0.0, 0.0, 0.0]  # the cause is gone...
    r = loop.stepped(50)
    assert (r["state"] == lib.FR_STATE_TRIPPED).all() and (
        r["tau"] == 0
    ).all()  # ...the latch holds
    assert (r["trip_cause"] == lib.FR_TRIP_Q2).all()
    loop.arm()  # re-armed from outside the RT thread
    r = loop.stepped(3)
    assert loop.state == "ENGAGED" and loop.trip_cause == "none"
    assert r["t"][0] == 0.0 and r["tau"][0] != 0.0


def test_limits_do_not_trip_while_disarmed():
    loop, _ = make(safety={"q2_limit_rad": 0.3})
    loop.backend.state = [0.0, 3.0, 0.0, 0.0]  # hanging
    loop.stepped(5)
    assert loop.state == "IDLE"


def test_torque_clamped_and_counted():
    loop, _ = make(safety={"tau_max_nm": 0.05})
    loop.arm()
    r = loop.stepped(5)
    assert np.abs(r["tau"]).max() == pytest.approx(0.05)
    assert (r["flags"][np.abs(r["tau_cmd"]) > 0.05] & 1).all()
    assert loop.stats()["clamped"] == int((np.abs(r["tau_cmd"]) > 0.05).sum()) > 0


def test_parameters_change_at_a_tick_boundary():
    loop, cfg = make()
    loop.arm()
    loop.stepped(10)
    cfg2 = config.replace(cfg, {"controller.fl.kp": 5.0})
    sp = params.safety_params(cfg2)
    sp.tau_max_nm = 0.01
    loop.stage(params.loop_params(cfg2), sp)
    assert loop.pending
    with pytest.raises(Exception, match="pending"):
        loop.stage(params.loop_params(cfg2))
    r = loop.stepped(2)
    assert not loop.pending and loop.stats()["params_applied"] == 1
    assert (r["flags"] & 2).tolist() == [2, 0]  # the tick that took the set
    assert np.abs(r["tau"]).max() <= 0.01  # both halves of the set, in that tick
    assert loop.state == "ENGAGED"
    bad = params.loop_params(cfg2)
    bad.period_s = 0.002
    with pytest.raises(Exception, match="period"):
        loop.stage(bad)


@pytest.mark.rt
def test_stepped_refuses_while_realtime_thread_runs():
    loop, cfg = make()
    loop.start_rt(priority=10, require_realtime=False, hold_dma_latency=False)
    try:
        with pytest.raises(Exception, match="stepped"):
            loop.stepped(1)
    finally:
        loop.stop_rt()


def test_a_late_tick_estimates_velocity_over_the_time_that_passed():
    """A wake 2.5 periods late skips 2 periods: the sim plant moves on through
    them with the torque held (as a real plant would), and the velocity
    estimate divides by the 3 periods between its two samples."""
    loop, _ = make(kind="none", safety={"max_consecutive_overruns": 0, "dq1_limit_rad_s": 0})
    loop.backend.state = [0.0, 0.0, 2.0, 0.0]  # the arm turning at 2 rad/s, nothing applied
    r = loop.stepped(4, wake_late_ns=[0, 0, int(2.5 * PERIOD_NS), 0])
    assert r["tick"].tolist() == [0, 1, 4, 5]
    # friction slows the free arm a little; the estimates stay near 2 rad/s
    assert r["dq1_est"][1] == pytest.approx(2.0, rel=0.02)
    assert r["dq1_est"][2] == pytest.approx(2.0, rel=0.02)  # (q(4T) - q(T)) / 3T
    assert r["dq1_est"][3] == pytest.approx(2.0, rel=0.02)
    assert r["q1_m"][2] - r["q1_m"][1] == pytest.approx(3 * 2.0e-3, rel=0.02)


def smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def test_engagement_with_the_arm_off_the_reference_does_not_kick():
    """The arm rests at q1 = 1 rad while q_d1(0) = 0: with reference.ramp_s
    the reference starts where the arm is and blends into A sin(wt), so
    e1(0) = de1(0) = 0 and the first torque is small."""
    ramp, w = 1.0, 2.5
    loop, _ = make(reference={"ramp_s": ramp, "omega_rad_s": w})
    loop.backend.state = [1.0, 0.0, 0.0, 0.0]
    loop.stepped(3)
    loop.arm()
    r = loop.stepped(2000)
    assert loop.state == "ENGAGED"
    t = r["t"]
    assert r["qd1"][0] == pytest.approx(1.0, abs=1e-12) and r["dqd1"][0] == 0.0
    assert abs(r["tau"][0]) < 1e-9
    s = smoothstep(t / ramp)
    assert np.allclose(r["qd1"], 1.0 + s * (np.sin(w * t) - 1.0), atol=1e-12)
    # torque grows from zero (with the reference blended from 0 instead,
    # the first tick would apply about 0.7 N·m here, as without a ramp)
    assert np.abs(r["tau"][:5]).max() < 0.05


def test_engagement_off_the_reference_without_a_ramp_kicks():
    loop, _ = make()
    loop.backend.state = [1.0, 0.0, 0.0, 0.0]
    loop.stepped(3)
    loop.arm()
    r = loop.stepped(1)
    assert r["qd1"][0] == 0.0 and abs(r["tau"][0]) > 0.3


def test_a_reference_change_while_armed_is_blended_in():
    ramp = 2.0
    loop, cfg = make(reference={"ramp_s": ramp, "omega_rad_s": 1.0, "amplitude_rad": 1.0})
    loop.arm()
    before = loop.stepped(3000)
    cfg2 = config.replace(cfg, {"reference.amplitude_rad": 0.5, "reference.omega_rad_s": 2.0})
    loop.stage(params.loop_params(cfg2))
    r = loop.stepped(3000)
    assert r["flags"][0] & 2
    t, t0 = r["t"], r["t"][0]
    s = smoothstep((t - t0) / ramp)
    old, new = np.sin(t), 0.5 * np.sin(2.0 * t)
    assert np.allclose(r["qd1"], old + s * (new - old), atol=1e-12)
    # no step at the change: the first step is the old reference's own
    assert r["qd1"][0] - before["qd1"][-1] == pytest.approx(
        np.sin(t0) - np.sin(t0 - 1e-3), rel=1e-9
    )
    assert loop.state == "ENGAGED"


def test_filtered_velocity_over_a_late_tick_uses_the_pole_to_the_nth():
    """Over n periods the first-order filter's pole is a^n (the exact
    discretisation), so a late tick weighs the new sample as n on-time ticks
    with the same difference quotient would."""
    fc, T = 5.0, 1e-3
    loop, _ = make(
        kind="none",
        velocity={"method": "filtered", "cutoff_hz": fc},
        safety={"max_consecutive_overruns": 0, "dq1_limit_rad_s": 0},
    )
    loop.backend.state = [0.0, 0.0, 2.0, 0.0]
    r = loop.stepped(3, wake_late_ns=[0, 0, int(2.5 * PERIOD_NS)])
    a = math.exp(-2 * math.pi * fc * T)
    q = r["q1_m"]
    d1 = (1 - a) * (q[1] - q[0]) / T
    d4 = a**3 * d1 + (1 - a**3) * (q[2] - q[1]) / (3 * T)
    assert r["dq1_est"][0] == 0.0
    assert r["dq1_est"][1] == pytest.approx(d1, rel=1e-12)
    assert r["dq1_est"][2] == pytest.approx(d4, rel=1e-12)


def test_a_reference_change_during_a_blend_waits_for_its_end():
    """Taken mid-blend, a new reference would step q_d1 from the blended value
    to the old target: the set waits, whole, for the blend to end; a set
    that leaves the reference alone is taken at once."""
    ramp = 1.0
    loop, cfg = make(reference={"ramp_s": ramp, "omega_rad_s": 1.0})
    loop.backend.state = [0.3, 0.0, 0.0, 0.0]
    loop.stepped(2)
    loop.arm()
    loop.stepped(200)  # t = 0.2 s: blending from q1 = 0.3
    gains = config.replace(cfg, {"controller.fl.kp": 2.5})
    loop.stage(params.loop_params(gains))
    assert loop.stepped(1)["flags"][0] & 2  # taken at once
    new = config.replace(gains, {"reference.amplitude_rad": 0.5})
    loop.stage(params.loop_params(new))
    r = loop.stepped(1500)
    taken = np.nonzero(r["flags"] & 2)[0]
    assert len(taken) == 1 and r["t"][taken[0]] == pytest.approx(ramp + 0.001)
    assert np.abs(np.diff(r["qd1"])).max() < 3e-3  # no step anywhere
    assert loop.counts() == (1, 0, 2)


def test_counts_follow_the_records():
    loop, _ = make(safety={"q1_limit_rad": 1.0})
    assert loop.counts() == (0, 0, 0)
    loop.arm()
    r = loop.stepped(2)
    assert loop.counts() == (1, 0, 0) and r["flags"][0] & 4 and not r["flags"][1] & 4
    loop.backend.state = [1.5, 0.0, 0.0, 0.0]
    r = loop.stepped(2)
    assert loop.counts() == (1, 1, 0) and r["flags"][0] & 8 and not r["flags"][1] & 8


def test_pid_in_the_loop_integrates_over_skipped_periods():
    """The loop passes the time since the previous sample to the controller:
    tau_pid over a late tick matches numpy fed the records' own inputs."""
    from oracle import npref

    loop, cfg = make(kind="pid", safety={"max_consecutive_overruns": 0})
    loop.arm()
    late = [0] * 5 + [int(2.5 * PERIOD_NS)] + [0] * 4 + [int(1.2 * PERIOD_NS)] + [0] * 3
    r = loop.stepped(len(late), wake_late_ns=late)
    pid = cfg.controller.pid
    ref = npref.PidRef(list(pid.k_pd), list(pid.k_i), 1e-3)
    prev = None
    for rec in r:
        dt = None if prev is None else (int(rec["tick"]) - prev) * 1e-3
        tau = ref.step(
            [rec["q1_m"], rec["q2_m"]],
            [rec["dq1_est"], rec["dq2_est"]],
            rec["qd1"],
            rec["dqd1"],
            dt=dt,
        )
        assert rec["tau_cmd"] == pytest.approx(tau, rel=1e-12, abs=1e-15)
        prev = int(rec["tick"])
    assert np.diff(r["tick"]).max() == 3  # the late tick skipped two periods
