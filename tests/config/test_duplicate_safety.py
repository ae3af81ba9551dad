"""A second `safety:` block must not silently replace the first: that reset
seven limits to their defaults while `check` said "ok" (a safety defect in
its own right).  Duplicate keys are errors naming the key and both lines."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import ROOT

from furuta_rt import config
from furuta_rt.engine import checks

TWO_SAFETY_BLOCKS = """\
controller: {kind: fl}
safety:
  q1_limit_rad: 1.5
  q2_limit_rad: 0.3
  dq1_limit_rad_s: 10
  tau_max_nm: 2.0
reference: {amplitude_rad: 0.5}
safety:
  jump_limit_rad: 0.2
"""


def test_a_second_safety_block_is_an_error_naming_both_lines():
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text(TWO_SAFETY_BLOCKS, source="rig.yaml")
    msg = str(ei.value)
    assert ei.value.path == "safety"
    assert "duplicate key safety" in msg and "line 2" in msg and "line 8" in msg
    assert msg.startswith("rig.yaml: line 8")


def test_check_refuses_it_with_exit_2(tmp_path):
    p = tmp_path / "rig.yaml"
    p.write_text(TWO_SAFETY_BLOCKS)
    cfg, errors, _ = checks.check_text(TWO_SAFETY_BLOCKS, (), str(p))
    assert cfg is None and len(errors) == 1
    proc = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "check", "--config", str(p)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "duplicate key safety" in proc.stdout and "ok" not in proc.stdout.split()[-1:]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    "text, path",
    [
        ("safety:\n  tau_max_nm: 1\n  tau_max_nm: 5\n", "safety.tau_max_nm"),
        ("safety: {q1_limit_rad: 1, q1_limit_rad: 6}\n", "safety.q1_limit_rad"),
        ("controller:\n  pid: {k_i: [0, 0]}\n  pid: {k_pd: [1, 1, 1, 1]}\n", "controller.pid"),
    ],
)
def test_any_duplicate_key_is_an_error_naming_its_path(text, path):
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text(text)
    assert ei.value.path == path
    assert f"duplicate key {path}" in str(ei.value)


def test_the_limits_of_a_single_block_are_kept():
    cfg = config.load_config_text(TWO_SAFETY_BLOCKS.rsplit("safety:", 1)[0])
    assert cfg.safety.q1_limit_rad == 1.5 and cfg.safety.tau_max_nm == 2.0
