"""Configs layered from several files (``--config A --config B``, later wins,
mappings merged key by key) on every command that takes --config.  A second
--config used to replace the first silently: `run --config fl-fast.yaml
--config over.yaml` (over.yaml setting only controller.fl.kp) ran q_d1 =
sin(1 t), the default, not fl-fast's sin(2.5 t)."""

from __future__ import annotations

import json

import click
import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.cli import main
from furuta_rt.config import layers

FL_FAST = str(CONFIGS / "paper" / "fl-fast.yaml")


@pytest.fixture
def over(tmp_path):
    p = tmp_path / "over.yaml"
    p.write_text("controller:\n  fl: {kp: 3.5}\n")
    return str(p)


def cli(*args: str):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_merge_is_deep_for_mappings_and_whole_for_the_rest():
    a = {"x": {"y": 1, "z": [1, 2]}, "k": 1}
    b = {"x": {"z": [3]}, "n": None}
    assert layers.merge(a, b) == {"x": {"y": 1, "z": [3]}, "k": 1, "n": None}
    assert a == {"x": {"y": 1, "z": [1, 2]}, "k": 1}  # neither input changed


def test_the_later_file_wins_and_the_earlier_one_stays(over):
    r = cli("config", "show", "--config", FL_FAST, "--config", over)
    assert r.exit_code == 0, r.output
    cfg = config.validate(yaml.safe_load(r.output))  # what it shows is a config
    assert cfg.controller.fl.kp == 3.5  # over.yaml
    assert cfg.reference.omega_rad_s == 2.5  # fl-fast.yaml, not the default 1
    assert cfg.controller.fl.delta1 == 6.0  # the rest of the fl mapping kept


def test_set_beats_every_file(over):
    r = cli("config", "show", "--config", FL_FAST, "--config", over, "--set",
            "controller.fl.kp=4", "controller.fl.kp")  # fmt: skip
    assert r.exit_code == 0 and r.output.strip() == "4.0", r.output


def test_free_run_of_two_files_is_the_layered_experiment(over, tmp_path):
    out = tmp_path / "s.json"
    r = cli("run", "--free-run", "--config", FL_FAST, "--config", over,
            "--set", "experiment.duration_s=1", "--set", "experiment.window_s=[0.5, 1]",
            "--summary-json", str(out))  # fmt: skip
    assert r.exit_code == 0, r.output
    s = json.loads(out.read_text())
    assert [x["path"] for x in s["config"]["layers"]] == [
        str(CONFIGS.resolve() / "paper" / "fl-fast.yaml"),
        str((tmp_path / "over.yaml").resolve()),
    ]
    assert all(len(x["sha256"]) == 64 for x in s["config"]["layers"])


def test_an_error_names_the_file_that_set_the_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  fl: {kp: -1}\n")
    r = cli("check", "--config", FL_FAST, "--config", str(bad))
    assert r.exit_code == 2
    assert "controller.fl.kp" in r.output and f"in {bad}" in r.output, r.output
    r = cli("run", "--free-run", "--config", FL_FAST, "--config", str(bad))
    assert r.exit_code == 2 and f"in {bad}" in r.output, r.output


def test_check_of_layers_is_ok_when_the_merge_is(over):
    r = cli("check", "--config", FL_FAST, "--config", over)
    assert r.exit_code == 0, r.output


def _config_options(cmd: click.Command, name: str = "furuta-rt"):
    if isinstance(cmd, click.Group):
        for sub_name, sub in cmd.commands.items():
            yield from _config_options(sub, f"{name} {sub_name}")
    for p in cmd.params:
        if isinstance(p, click.Option) and "--config" in p.opts:
            yield name, p


def test_every_config_option_takes_layers():
    """Every --config is repeatable and layered; `report --config` alone is
    a list of experiments (one report each), not layers."""
    found = list(_config_options(main))
    assert len(found) >= 20
    for name, p in found:
        if name == "furuta-rt report":
            continue
        assert p.multiple and p.callback is layers.click_callback, name
