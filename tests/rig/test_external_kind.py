"""FR_CTRL_EXTERNAL on the free-run clock (virtual time: no wall clock in
these): the tick applies the newest action of the slot, clamps it at the
tick's torque limit, and with no new action for more than stale_ticks it
trips action_stale with zero torque in that very tick."""

from __future__ import annotations

import math

import numpy as np
import pytest

from furuta_rt import config, params
from furuta_rt.controllers import external
from furuta_rt.core import Loop, lib, records, trip_name
from furuta_rt.hw import plant
from furuta_rt.hw.sim import SimBackend
from furuta_rt.runtime.action import ActionSlot

STALE_S = 0.02  # 20 ticks at 1 ms


def _cfg(*extra):
    over = [
        "controller.kind=external",
        f"controller.external.stale_s={STALE_S}",
        "safety.tau_max_nm=0.5",
        "safety.encoder_stuck_rad=0",
        *extra,
    ]
    return config.load_config_text("", over)


def _loop(cfg, slot):
    be = SimBackend(plant.plant_params(cfg), cfg.loop.period_s)
    be.state = [0.0, math.pi, 0.0, 0.0]  # hanging: a hanging kind has no q2 limit
    loop = Loop(params.loop_params(cfg), params.safety_params(cfg), be)
    if slot is not None:
        lib.fr_loop_attach_action(loop._ptr, slot.ptr)
    return loop


def test_stale_ticks_round_up_to_whole_periods():
    assert external.stale_ticks(0.02, 0.001) == 20
    assert external.stale_ticks(0.0205, 0.001) == 21
    assert external.stale_ticks(1e-6, 0.001) == 1


def test_the_action_is_applied_and_clamped_in_the_tick():
    cfg = _cfg()
    slot = ActionSlot.create()  # private memory
    loop = _loop(cfg, slot)
    loop.arm()
    slot.write(0.2)
    recs, _ = loop.run(5)
    assert (recs["state"] == lib.FR_STATE_ENGAGED).all()
    assert recs["tau"][0] == 0.0  # the engaging tick: reset, the write came before it
    n = slot.write(0.3)
    recs, _ = loop.run(3)
    assert np.all(recs["tau"] == 0.3) and slot.acked == n
    slot.write(2.0)  # beyond safety.tau_max_nm: the tick clamps it
    recs, _ = loop.run(1)
    assert recs["tau"][0] == 0.5 and recs["flags"][0] & lib.FR_RECF_CLAMPED


def test_a_stale_writer_trips_by_name_with_zero_torque():
    cfg = _cfg()
    slot = ActionSlot.create()
    loop = _loop(cfg, slot)
    loop.arm()
    loop.run(1)
    slot.write(0.25)
    recs, _ = loop.run(40)  # the writer writes nothing more
    stale = external.stale_ticks(STALE_S, 0.001)
    tripped = np.nonzero(recs["flags"] & lib.FR_RECF_TRIPPED)[0]
    assert len(tripped) == 1
    k = int(tripped[0])
    # taken at tick 0, then stale_ticks ticks without a new one are allowed
    assert k == stale + 1
    assert np.all(recs["tau"][:k] == 0.25)
    assert np.all(recs["tau"][k:] == 0.0)
    assert trip_name(int(recs["trip_cause"][k])) == "action_stale"
    assert loop.trip_cause == "action_stale"
    slot.write(0.25)  # a late action does not un-trip
    recs, _ = loop.run(5)
    assert np.all(recs["tau"] == 0.0) and np.all(recs["state"] == lib.FR_STATE_TRIPPED)


def test_writing_every_period_never_trips():
    cfg = _cfg()
    slot = ActionSlot.create()
    loop = _loop(cfg, slot)
    loop.arm()
    out = records(0)
    for k in range(30):
        slot.write(0.01 * math.sin(k))
        recs, _ = loop.run(10)  # 10 ticks per action, under the 20-tick bound
        out = np.concatenate([out, recs])
    assert (out["state"] == lib.FR_STATE_ENGAGED).all()


def test_without_a_slot_the_kind_trips_at_once():
    loop = _loop(_cfg(), None)
    loop.arm()
    recs, _ = loop.run(2)
    assert trip_name(int(recs["trip_cause"][0])) == "action_stale"
    assert recs["tau"][0] == 0.0


def test_a_non_finite_action_trips_nonfinite():
    slot = ActionSlot.create()
    loop = _loop(_cfg(), slot)
    loop.arm()
    loop.run(1)
    slot.write(math.nan)
    recs, _ = loop.run(1)
    assert loop.trip_cause == "nonfinite" and recs["tau"][0] == 0.0


def test_one_writer_at_a_time():
    slot = ActionSlot.create()
    slot.claim()
    slot.claim()  # the same process again: fine
    other = ffi_claim(slot, 1)  # pid 1 is alive and not us
    assert other == lib.FR_ESTATE
    slot.release()
    assert ffi_claim(slot, 1) == lib.FR_OK


def ffi_claim(slot, pid):
    from furuta_rt.core import ffi

    return lib.fr_action_claim(slot.ptr, pid, 0, ffi.new("int32_t *"))


def test_stale_s_is_checked():
    with pytest.raises(config.ConfigError, match="controller.external.stale_s"):
        _cfg("controller.external.stale_s=0")
