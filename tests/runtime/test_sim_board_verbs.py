"""`furuta-rt sim` on the simulated Sensoray board (backend.kind: s626,
backend.s626.library: simulated) through the daemon: a rehearsal of
docs/commissioning.md needs to lift the pendulum into the catch window after
`arm`, and `sim place` answered "sim commands need backend.kind: sim".
place, push, hold and release act on the board's state file; hold and
release on the C sim backend too."""

from __future__ import annotations

import math
import time

import pytest
import yaml
from conftest import CONFIGS
from daemonhelp import BASE, Daemon, Notify

from furuta_rt import config
from furuta_rt.config import layers
from furuta_rt.config.layers import read_raw
from furuta_rt.hw import plant, simboard
from furuta_rt.hw.sim import SimBackend
from furuta_rt.runtime import simcmd
from furuta_rt.runtime.errors import SupervisorError

SIMCFG = CONFIGS / "rig" / "s626-simulated.yaml"
HANGING = {
    "backend": {"s626": {"pendulum_at_start": "hanging"}, "simulated": {"start": "hanging"}},
    # the stuck-encoder check off: `sim hold` pins the pendulum, and once the loop
    # engages on it the check trips unless the release comes within a time that
    # depends on the machine's load, which this test cannot control (the check
    # has its own tests: tests/hw/test_stuck_encoder.py)
    "safety": {**BASE["safety"], "heartbeat_timeout_s": 2.0, "encoder_stuck_rad": 0.0},
}


def board() -> simboard.SimBoard:
    return simboard.SimBoard(simboard.state_path_for("/dev/comedi0"))


def test_hold_and_release_on_the_sim_backend():
    cfg = config.load_config(CONFIGS / "paper" / "fl-fast.yaml")
    be = SimBackend(plant.plant_params(cfg), 1e-3)
    be.state = [0.0, 0.3, 0.0, 0.0]
    be.read()
    simcmd.apply(be, cfg, hold=[None, 0.3])
    for _ in range(200):
        be.write(0.0)
    assert be.state[1] == 0.3 and be.state[3] == 0.0  # held, at rest
    assert simcmd.apply(be, cfg, release=True) == {"release": True}
    for _ in range(200):
        be.write(0.0)
    assert be.state[1] > 0.35  # falls once let go


def test_a_real_board_has_no_sim_verbs():
    cfg = config.load_config(CONFIGS / "rig" / "s626.yaml")
    with pytest.raises(SupervisorError, match="backend.s626.library: simulated"):
        simcmd.apply(object(), cfg, release=True)  # type: ignore[arg-type]


def test_bad_holds_are_refused():
    cfg = config.load_config(CONFIGS / "paper" / "fl-fast.yaml")
    be = SimBackend(plant.plant_params(cfg), 1e-3)
    for bad in ([None, None], [0.0], [math.nan, 0.0], ["a", 0.0], 3):
        with pytest.raises(SupervisorError, match="hold"):
            simcmd.apply(be, cfg, hold=bad)


def test_commissioning_rehearsal_through_the_daemon(tmp_path):
    """arm waits for the catch with the pendulum hanging; `sim hold --q2 0`
    lifts it upright into the window and the loop engages; `sim release`
    lets go and the controller keeps it up; push and place reach the board;
    stall (sim only) is refused with a message."""
    p = tmp_path / "rig.yaml"
    p.write_text(yaml.safe_dump(layers.merge(read_raw(SIMCFG), HANGING)))
    d = Daemon(p, Notify(tmp_path))
    try:
        d.cli("arm")
        time.sleep(0.5)
        st = d.status()
        assert st["state"] == "ARMED" and st["waiting_for"] == "catch"  # hanging: the tick waits
        assert "waiting for the catch: 0 of 50 ticks" in d.cli("status").stdout
        r = d.cli("sim", "hold", "--q2", "0")
        assert "holding: pendulum at 0 rad" in r.stdout
        assert board().state().hold_mask == 2
        # let go once it engages: the controller acts on a held pendulum that
        # cannot move (on a rig a long hold trips encoder_stuck; off here)
        end = time.monotonic() + 20
        while d.status()["state"] != "ENGAGED" and time.monotonic() < end:
            time.sleep(0.01)
        assert d.request("sim", release=True) == {"ok": True, "release": True}
        assert board().state().hold_mask == 0
        time.sleep(1.0)
        st = d.status()
        assert st["state"] == "ENGAGED", st  # balanced once let go (else: the cause)
        assert st["waiting_for"] is None and "waiting" not in d.cli("status").stdout
        r = d.cli("sim", "push", "--tau-arm", "0.05", "--seconds", "0.2")
        assert "pushed" in r.stdout
        assert board().state().push_tau[0] in (0.05, 0.0)  # in force, or just over
        r = d.cli("sim", "release")
        assert "released: both joints move freely" in r.stdout
        d.cli("disarm")
        d.wait_state("DISARMED", timeout=20)
        # placed hanging at rest, where it stays: a pendulum placed off the
        # bottom swings, and where it is when the state is read would depend
        # on the machine's load (0.2019 rad off once, at 3.0 rad)
        d.cli("sim", "place", "0.5", str(math.pi), "0", "0")
        q = board().state().x
        assert abs(q[0] - 0.5) < 0.05 and abs(abs(q[1]) - math.pi) < 0.05
        r = d.cli("sim", "stall", "--seconds", "0.1", check=False)
        assert r.returncode != 0 and "stall is for backend.kind: sim" in r.stderr
        assert "Traceback" not in r.stderr
    finally:
        d.stop()


def test_without_a_daemon_sim_acts_on_the_board_for_hw_calibrate(tmp_path):
    """`hw calibrate` has the board and no daemon runs: `sim place` (the
    hand turning the arm a full turn) goes to the board's state file."""
    from daemonhelp import cli

    from furuta_rt.hw import s626

    cfg = config.load_config(SIMCFG)
    s626.prepare_simulated(cfg, reset=True)
    r = cli("sim", "place", "--config", str(SIMCFG), str(2 * math.pi), "0", "0", "0")
    assert "no daemon running: done on the simulated board's state file" in r.stdout
    assert abs(board().state().x[0] - 2 * math.pi) < 0.05
    r = cli("sim", "place", "--config", str(CONFIGS / "paper" / "fl-fast.yaml"),
            "0", "0", "0", "0", check=False)  # fmt: skip
    assert r.returncode == 1 and "no furuta-rt daemon" in r.stderr
