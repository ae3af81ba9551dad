"""The env on the rig, through the daemon, against the simulated Sensoray
board in real time (backend.kind: s626, library: simulated): reset() brings
the pendulum to the task's start by itself, a step writes the action slot
and observes the daemon's ring, a stale writer trips action_stale with zero
torque, and a trip ends the episode terminated with its cause.

No wall-clock luck: the stale bound (0.5 s) is 25 control periods, what the
test waits for is polled with generous timeouts, and the trip is checked
by its record, not by when it came."""

from __future__ import annotations

import math
import os
import shutil
import stat
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, ROOT
from daemonhelp import BASE, Daemon, Notify

from furuta_rt.config import ConfigError, layers
from furuta_rt.config.layers import read_raw
from furuta_rt.core import lib
from furuta_rt.rig.env import RigEnv
from furuta_rt.runtime import client

SIMCFG = CONFIGS / "rig" / "s626-simulated.yaml"
RIG = {
    "controller": {"kind": "external", "external": {"stale_s": 0.5}},
    "backend": {"s626": {"pendulum_at_start": "hanging"}, "simulated": {"start": "hanging"}},
    # the stuck-encoder check on, as on a rig (a pendulum resting at the bottom
    # no longer trips it); the rest as the daemon tests
    "safety": BASE["safety"],
    "swing_up": {"let_down": True},
    "arming": {"catch_hold_s": 0.05, "catch_q2_rad": 0.1},
    "loop": BASE["loop"],
    "log": BASE["log"],
}


NOBODY = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
SYSPY = "/usr/bin/python3"
OPEN_AS_NOBODY = """
import os, sys
for flags in (os.O_RDWR, os.O_RDONLY):
    try:
        os.open(sys.argv[1], flags)
        print("opened")
    except PermissionError:
        print("refused")
"""


@pytest.fixture
def rig(tmp_path):
    tmp = tmp_path
    p = tmp / "rig.yaml"
    p.write_text(yaml.safe_dump(layers.merge(read_raw(SIMCFG), RIG)))
    d = Daemon(p, Notify(tmp))
    env = RigEnv("SwingUp", config=p, control_period_s=0.02, episode_s=0.4)
    try:
        yield d, env
    finally:
        env.close()
        d.stop()


def _hanging(q2: float) -> float:
    return abs(math.remainder(q2 - math.pi, 2 * math.pi))


def test_reset_reaches_the_start_from_a_swinging_pendulum(rig):
    d, env = rig
    env.reset()
    d.request("rest")  # DISARMED, then a swing the reset must take out
    d.wait_state("DISARMED", timeout=60)
    assert d.request("sim", state=[0.6, 2.2, 0.0, 2.0])["ok"]
    time.sleep(0.2)
    obs, info = env.reset()
    st = d.status()
    assert st["state"] == "ENGAGED" and st["controller"] == "external"
    assert _hanging(obs[1]) < 0.15, obs  # hanging ...
    assert abs(obs[0]) <= 0.15 + 1e-9, obs  # ... with the arm centred (env.start_q1_rad)
    assert abs(obs[2]) < 0.5 and abs(obs[3]) < 0.5, obs  # at rest
    assert set(info["rest"]) == {"q1", "q2"}  # where the let-down ended


def test_an_episode_steps_and_is_truncated_on_time(rig):
    d, env = rig
    obs, _ = env.reset()
    rng = np.random.default_rng(0)
    seen = []
    for k in range(100):
        obs, r, term, trunc, info = env.step(rng.uniform(-0.2, 0.2, 1))
        assert obs.shape == (4,) and np.all(np.isfinite(obs)) and math.isfinite(r)
        assert not term, info
        assert info["acked"] == info["action"]  # the tick took this step's action
        seen.append(info["tick"])
        if trunc:
            break
    assert trunc and len(seen) == 20  # 0.4 s of 20 ms steps
    assert np.all(np.diff(seen) >= 20)  # a control period of ticks between steps
    assert info["trip_cause"] == "none"


def test_a_stale_writer_trips_by_name_with_zero_torque_and_ends_the_episode(rig):
    d, env = rig
    env.reset()
    env.step([0.3])  # then this process writes nothing
    st = d.wait_state("TRIPPED", timeout=30)
    assert st["trip_cause"] == "action_stale"
    ring = client.observe_ring(env._target, st["ring"])
    recs = ring.peek_latest(2000)
    trip = recs[(recs["flags"] & lib.FR_RECF_TRIPPED) != 0]
    assert len(trip) and trip[-1]["tau"] == 0.0
    after = recs[recs["tick"] >= trip[-1]["tick"]]
    assert np.all(after["tau"] == 0.0)  # zero torque from the tripping tick on
    before = recs[(recs["tick"] < trip[-1]["tick"]) & (recs["state"] == lib.FR_STATE_ENGAGED)]
    assert len(before) and before[-1]["tau"] == pytest.approx(0.3 * env.tau_max_nm)
    obs, r, term, trunc, info = env.step([0.0])
    assert term and not trunc and info["trip_cause"] == "action_stale"


def _try_slot(name: str) -> subprocess.CompletedProcess:
    """Open and claim the slot from another process."""
    code = (
        "import os, sys\n"
        "from furuta_rt.runtime.action import ActionSlot\n"
        "try:\n"
        f"    s = ActionSlot.open({name!r}, {{0, os.geteuid()}}); s.claim(); print('claimed')\n"
        "except (PermissionError, RuntimeError) as e:\n"
        "    print(type(e).__name__, e)\n"
    )
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60
    )


def test_one_writer_and_the_slot_is_private(rig):
    d, env = rig
    name = d.status()["action_slot"]
    assert stat.S_IMODE(os.stat("/dev/shm" + name).st_mode) == 0o600
    r = _try_slot(name)  # the env of this process holds it
    assert "RuntimeError" in r.stdout and "one agent at a time" in r.stdout, r
    if os.geteuid() == 0 and shutil.which("setpriv") and os.access(SYSPY, os.X_OK):
        # an unprivileged user gets no way in: not to write, not to read
        r = subprocess.run(
            [*NOBODY, SYSPY, "-I", "-c", OPEN_AS_NOBODY, "/dev/shm" + name],
            capture_output=True,
            text=True,
            timeout=30,
            cwd="/",
        )
        assert r.stdout.split() == ["refused", "refused"], r
    env.close()  # gives the slot up: another agent may take it
    r = _try_slot(name)
    assert r.stdout.strip() == "claimed", r


def test_a_daemon_that_cannot_serve_the_task_is_named(rig):
    d, env = rig
    with pytest.raises(ConfigError, match="arming.mode"):
        RigEnv("Balance", config=d.cfg)  # Balance starts by the swing-up
    with pytest.raises(ConfigError, match="control_period_s"):
        RigEnv("SwingUp", config=d.cfg, control_period_s=0.5)  # not below stale_s


def test_balance_starts_by_the_swing_up_and_a_fall_ends_it(tmp_path):
    """arming.mode swing_up: reset() swings the pendulum up and the tick
    hands over to the external kind at the catch; with zero actions it
    falls, the episode ends with cause q2_limit and the rig is let down."""
    raw = layers.merge(read_raw(SIMCFG), RIG)
    raw["arming"]["mode"] = "swing_up"
    p = tmp_path / "rig.yaml"
    p.write_text(yaml.safe_dump(raw))
    d = Daemon(p, Notify(tmp_path))
    env = RigEnv("Balance", config=p, control_period_s=0.02, episode_s=5.0)
    try:
        obs, _ = env.reset()
        st = d.status()
        assert st["state"] == "ENGAGED" and st["mode"] == "control" and st["catches"] == 1
        assert abs(obs[1]) < 1.0  # caught near upright (swing_up.catch_q2_rad)
        for _ in range(250):
            obs, r, term, trunc, info = env.step([0.0])
            if term or trunc:
                break
        assert term and info["trip_cause"] == "q2_limit"
        assert abs(obs[1]) > env.q2_limit
        end = time.monotonic() + 30
        while d.status()["mode"] != "let_down" and d.status()["state"] != "DISARMED":
            assert time.monotonic() < end
            time.sleep(0.02)
    finally:
        env.close()
        d.stop()
