"""The serial link as a backend unit (furuta_rt/hw/link_unit.py): what the
rest of the package asks of it, answered by its KIND and nowhere else."""

from __future__ import annotations

import math
import os

import pytest

from furuta_rt import config, kalman
from furuta_rt.config import SCHEMA
from furuta_rt.engine import checks
from furuta_rt.hw import backends
from furuta_rt.study import identify

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EMU = os.path.join(ROOT, "configs", "rig", "link-emulated.yaml")
RIG = os.path.join(ROOT, "configs", "rig", "link.yaml")


def test_link_is_registered_and_offered():
    assert "link" in SCHEMA["backend"]["kind"].choices
    assert backends.get("link").name == "link"


@pytest.mark.parametrize("time_base, lag, virtual", [("wall", 1, False), ("ticks", 0, True)])
def test_the_emulated_device_on_each_time_base(time_base, lag, virtual):
    """Wall: the positions were sampled at the previous tick's command (one
    tick of lag, a real clock); ticks: the device steps a period first
    (no lag, the free-run and stepped clocks may drive it)."""
    cfg = config.load_config(EMU, [f"backend.link.emulated.time_base={time_base}"])
    k = backends.of(cfg)
    assert k.read_lag_ticks(cfg) == lag and k.virtual_time(cfg) is virtual
    assert backends.virtual_time_ok(cfg) is virtual
    assert identify.torque_delay(cfg) == 0.5 + lag  # identification aligns by it
    assert not k.drives_hardware(cfg) and k.needs_heartbeat and not k.batchable
    assert k.label(cfg) == "backend link (emulated device)"


def test_a_board_drives_hardware_and_lags_a_tick():
    cfg = config.load_config(RIG, [])
    k = backends.of(cfg)
    assert k.drives_hardware(cfg) and k.read_lag_ticks(cfg) == 1 and not k.virtual_time(cfg)
    assert k.label(cfg) == "backend link"


def test_the_kalman_gains_use_the_boards_counts():
    cfg = config.load_config(RIG, ["backend.link.counts_per_rev=[2000, 8000]"])
    assert kalman.resolution_rad(cfg) == [2 * math.pi / 2000, 2 * math.pi / 8000]
    emu = config.load_config(EMU, ["backend.link.counts_per_rev=null"])
    assert kalman.resolution_rad(emu) == [2 * math.pi / 4096] * 2  # emulated.counts_per_rev


def test_a_kalman_design_without_the_boards_counts_is_refused():
    """The board's own counts are known only once it is open: the Kalman
    gains are designed before, so the config must say them."""
    cfg = config.load_config(RIG, ["backend.link.counts_per_rev=null"])
    assert kalman.resolution_rad(cfg) == [0.0, 0.0]
    errs = [f for f in backends.findings(cfg) if f.level == "error"]
    assert [f.path for f in errs] == ["backend.link.counts_per_rev"]
    # hw probe is how one finds them: it is not refused for it
    assert backends.of(cfg).probe_errors(cfg) == []
    fine = config.load_config(
        RIG, ["backend.link.counts_per_rev=null", "velocity.method=difference"]
    )
    assert not [f for f in backends.findings(fine) if f.level == "error"]


def test_the_links_findings_reach_check():
    cfg = config.load_config(EMU, ["backend.link.watchdog_s=0.001"])
    found = checks.findings(cfg)
    assert any(f.path == "backend.link.watchdog_s" and f.level == "error" for f in found)


def test_identification_starts_hanging():
    emu = config.load_config(EMU, ["backend.link.pendulum_at_start=upright"])
    x = identify.excitation_config(emu, 0)
    assert x.backend.link.pendulum_at_start == "hanging"  # the emulated plant hangs
    assert backends.of(emu).hanging_start_problem(emu) is None
    rig = config.load_config(RIG, [])  # upright
    problem = backends.of(rig).hanging_start_problem(rig)
    assert problem is not None and problem.startswith("backend.link.pendulum_at_start")
