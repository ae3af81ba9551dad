"""The simulated board's starting pendulum and the backend's zero
(``backend.s626.pendulum_at_start``) kept in step: `hw calibrate` writes
both on the simulated board, and a config where they differ is refused
with a message naming both keys (it read q2 = pi with the pendulum upright
and tripped q2_limit with the arm far out)."""

from __future__ import annotations

import subprocess
import sys

import yaml
from conftest import CONFIGS, ROOT, cli_env
from hw.test_calibrate import run

from furuta_rt import config
from furuta_rt.engine import checks
from furuta_rt.hw import calibrate

SIMCFG = CONFIGS / "rig" / "s626-simulated.yaml"


def errors(*sets: str) -> list:
    cfg = config.load_config(SIMCFG, list(sets))
    return [f for f in checks.findings(cfg) if f.level == "error"]


def test_a_mismatch_is_an_error_naming_both_keys():
    (e,) = errors("backend.s626.pendulum_at_start=hanging")
    assert e.path == "backend.s626.pendulum_at_start"
    assert "backend.simulated.start (upright)" in e.allowed
    assert "backend.simulated.start: hanging" in e.allowed


def test_in_step_or_unset_is_no_error():
    assert errors() == []  # the shipped config: upright and upright
    assert errors("backend.s626.pendulum_at_start=hanging", "backend.simulated.start=hanging") == []


def test_the_real_board_has_no_simulated_start():
    cfg = config.load_config(CONFIGS / "rig" / "s626.yaml", [])
    assert not [f for f in checks.findings(cfg) if "simulated.start" in f.allowed]


def test_calibrate_snippet_on_the_simulated_board_keeps_them_in_step():
    res = run()
    sim = config.load_config(SIMCFG, [])
    snip = yaml.safe_load(calibrate.snippet_of(res, sim))["backend"]
    assert snip["s626"]["pendulum_at_start"] == "hanging"
    assert snip["simulated"] == {"start": "hanging"}
    real = config.load_config(CONFIGS / "rig" / "s626.yaml", [])
    assert "simulated" not in yaml.safe_load(calibrate.snippet_of(res, real))["backend"]


def test_check_refuses_the_mismatch_with_exit_2():
    p = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "check", "--config", str(SIMCFG),
         "--set", "backend.s626.pendulum_at_start=hanging"],
        cwd=ROOT, env=cli_env(), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 2, p.stdout + p.stderr
    assert "backend.s626.pendulum_at_start" in p.stdout + p.stderr
    assert "Traceback" not in p.stderr
