"""A backend is a unit: one KIND per backend module of furuta_rt/hw, asked
for everything backend-specific (no branch on the kind outside hw/)."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from conftest import CONFIGS, ROOT

from furuta_rt import config, kalman
from furuta_rt.config import SCHEMA
from furuta_rt.hw import backends


def test_the_schema_offers_the_registered_kinds():
    assert set(SCHEMA["backend"]["kind"].choices) == set(backends.registry())
    for name, k in backends.registry().items():
        assert k.name == name


def test_the_kalman_gains_ask_the_backend_for_its_resolution(monkeypatch):
    """A backend's own encoders, never plant.counts_per_rev for another one."""
    cfg = config.load_config(
        CONFIGS / "paper" / "fl-fast.yaml",
        ["velocity.method=kalman", "plant.counts_per_rev=1000"],
    )
    assert kalman.resolution_rad(cfg) == [2 * math.pi / 1000] * 2
    k_sim = kalman.gains(cfg)
    fine = dataclasses.replace(backends.get("sim"), resolution_rad=lambda c: [1e-5, 1e-5])
    monkeypatch.setitem(backends.registry(), "sim", fine)
    assert kalman.resolution_rad(cfg) == [1e-5, 1e-5]
    assert kalman.gains(cfg) != k_sim


RIGS = {
    "sim": CONFIGS / "paper" / "fl-fast.yaml",
    "s626": CONFIGS / "rig" / "s626-simulated.yaml",
    "link": CONFIGS / "rig" / "link-emulated.yaml",
}


def test_every_registered_kind_has_a_config_here():
    assert set(RIGS) == set(backends.registry())


@pytest.mark.parametrize("kind", sorted(RIGS))
def test_each_kind_answers_its_facts(kind):
    cfg = config.load_config(RIGS[kind], [])
    k = backends.of(cfg)
    assert k.name == kind
    assert len(k.resolution_rad(cfg)) == 2
    assert isinstance(k.virtual_time(cfg), bool) and not k.drives_hardware(cfg)
    assert k.needs_heartbeat == (kind != "sim") and k.batchable == (kind == "sim")


@pytest.mark.parametrize("kind", ["sim", "s626", "link"])
def test_the_unit_and_its_c_ops_agree_on_timed_io(kind):
    """BackendKind.timed_io (what the Python side reports) is the C ops'
    FR_BK_TIMED_IO (what the loop times): the s626 times its I/O, the link
    its round trip, the C plant does not."""
    rigs = {
        "s626": CONFIGS / "rig" / "s626-simulated.yaml",
        "link": CONFIGS / "rig" / "link-emulated.yaml",
        "sim": CONFIGS / "paper" / "fl-fast.yaml",
    }
    cfg = config.load_config(rigs[kind], [])
    b = backends.open_backend(cfg)
    try:
        assert b.timed_io == backends.of(cfg).timed_io == (kind != "sim")
    finally:
        b.safe_off()


def _backend_branch_patterns():
    """What a branch on the backend outside its unit looks like: the kind
    compared with a kind's name (either side, or in a tuple), an isinstance
    on a backend class of furuta_rt/hw, a config forced to a kind by name."""
    names = "|".join(sorted(backends.registry()))
    classes = sorted(
        m.group(1)
        for p in (ROOT / "furuta_rt" / "hw").glob("*.py")
        for m in re.finditer(r"^class (\w+)\((?:\w+\.)?Backend\)", p.read_text(), re.M)
    )
    assert {"SimBackend", "S626Backend", "LinkBackend"} <= set(classes)
    kind = r"""(?:\bkind\b|["']kind["']\]|\.name\b)"""
    lit = rf"""["']({names})["']"""
    return [
        re.compile(rf"{kind}\s*\)?\s*[!=]=\s*{lit}"),
        re.compile(rf"{lit}\s*[!=]=\s*[\w.\[\]\"'()]*{kind}"),
        re.compile(rf"{kind}\s*\)?\s+(?:not\s+)?in\s+[(\[{{][^)\]}}]*{lit}"),
        re.compile(rf"isinstance\([^)]*\b({'|'.join(classes)})\b"),
        re.compile(rf"""["']backend\.kind["']\s*:\s*{lit}"""),  # a dict of overrides
        re.compile(rf"""["']backend\.kind=({names})["']"""),  # a --set
    ]


def _branches(text):
    return [m.group(0) for pat in _backend_branch_patterns() for m in pat.finditer(text)]


def test_the_branch_grep_catches_each_form():
    caught = [
        'sim = cfg.backend.kind == "sim"',
        "if backends.of(cfg).name != 's626':",
        'if "link" == cfg.backend.kind:',
        'if cfg.backend.kind in ("sim", "link"):',
        "if isinstance(self.loop.backend, SimBackend):",
        "ok = isinstance(be, (S626Backend, LinkBackend))",
        'changes = {"backend.kind": "sim"}',
        'config.load_config(path, ["backend.kind=s626"])',
    ]
    for line in caught:
        assert _branches(line), line
    for line in ('if cmd == "sim":', "kind = backends.of(cfg)", 'for src in ("sim", "paper"):'):
        assert not _branches(line), line


def test_no_backend_branch_outside_hw():
    """Nothing outside furuta_rt/hw branches on the backend: it asks the
    unit (hw/backends.py), in every form _backend_branch_patterns knows."""
    hits = [
        f"{p.relative_to(ROOT)}: {b}"
        for p in (ROOT / "furuta_rt").rglob("*.py")
        if "hw" not in p.relative_to(ROOT).parts
        for b in _branches(p.read_text())
    ]
    assert not hits, hits


def test_the_async_mailbox_gives_the_latest_sample_and_the_posted_torque():
    """csrc/aio.c (its concurrency: the "aio" scenario of tests/c/tsan_harness.c)."""
    from furuta_rt.core import ffi, lib

    m, s = ffi.new("fr_aio *"), ffi.new("fr_aio_sample *")
    lib.fr_aio_init(m)
    assert lib.fr_aio_latest(m, s) == lib.FR_EAGAIN  # nothing received yet
    lib.fr_aio_publish(m, [0.1, -0.2], 1000)
    lib.fr_aio_publish(m, [0.3, -0.4], 2000)
    assert lib.fr_aio_latest(m, s) == lib.FR_OK
    assert (s.q[0], s.q[1], s.t_ns, s.count) == (0.3, -0.4, 2000, 2)
    seen, tau = ffi.new("uint32_t *"), ffi.new("double *")
    assert lib.fr_aio_take_tau(m, seen, tau) == 0  # nothing posted
    lib.fr_aio_post_tau(m, 0.25)
    lib.fr_aio_post_tau(m, 0.5)
    assert lib.fr_aio_take_tau(m, seen, tau) == 1 and tau[0] == 0.5
    assert lib.fr_aio_take_tau(m, seen, tau) == 0


def test_each_kind_says_which_simulated_rig_takes_the_sim_verbs():
    """The sim verbs go to the unit's rig: the C plant only while a daemon
    holds it open, the simulated board with or without a daemon (its state
    file outlives processes), a real board never."""
    from furuta_rt.hw import plant
    from furuta_rt.hw.sim import SimBackend

    sim = config.load_config(CONFIGS / "paper" / "fl-fast.yaml", [])
    assert backends.sim_rig(sim) is None
    be = SimBackend(plant.plant_params(sim), sim.loop.period_s)
    rig = backends.sim_rig(sim, be)
    assert rig is not None
    rig.place([0.1, 0.2, 0.0, 0.0])  # taken at the backend's next read
    be.read()
    assert list(be.state) == [0.1, 0.2, 0.0, 0.0]
    board = config.load_config(CONFIGS / "rig" / "s626-simulated.yaml", [])
    assert backends.sim_rig(board) is not None
    with pytest.raises(ValueError, match="stall is for backend.kind: sim"):
        backends.sim_rig(board).stall(1.0)  # type: ignore[union-attr]
    real = config.load_config(
        CONFIGS / "rig" / "s626-simulated.yaml", ["backend.s626.library=libcomedi.so.0"]
    )
    assert backends.sim_rig(real, be) is None


def test_the_model_run_is_asked_of_the_unit_that_simulates_the_model():
    """identify's prediction runs any config on its own model: the overrides
    come from the unit that declares model_run (the C plant), not a name."""
    cfg = config.load_config(RIGS["s626"], [])
    ch = backends.model_run(cfg)
    assert ch["backend.kind"] == "sim" and ch["plant.counts_per_rev"] == 0
    run = config.replace(cfg, ch, "test")
    assert backends.of(run).model_run is not None
    assert all(v is None for v in run.plant.model.to_dict().values())


def test_the_sim_rigs_held_push_is_exact_in_ticks_and_ended_by_end_push():
    from furuta_rt.core import Loop
    from furuta_rt.engine import experiment

    cfg = config.load_config(RIGS["sim"], ["plant.initial_state.q2_rad=3.0"])

    def run(push, end):
        loop = experiment.build_loop(cfg, backends.open_backend(cfg))
        assert isinstance(loop, Loop)
        rig = backends.sim_rig(cfg, loop.backend)
        if push:
            rig.held_push(0.0, 0.2)
        r1 = loop.run(50)[0]["q2"].copy()
        if end:
            rig.end_push()
        return r1, loop.run(50)[0]["q2"].copy()

    free, pushed, ended = run(False, False), run(True, False), run(True, True)
    assert free[0][0] == pushed[0][0] and (free[0][1:] != pushed[0][1:]).all()  # from its write
    np.testing.assert_array_equal(pushed[0], ended[0])
    assert (ended[1] != pushed[1]).any()  # ended: the plant runs free again
    board = backends.sim_rig(config.load_config(RIGS["s626"], []))
    with pytest.raises(ValueError, match="plant.push needs backend.kind: sim"):
        board.held_push(0.0, 0.1)
