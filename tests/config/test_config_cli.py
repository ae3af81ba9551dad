"""Config loading, overrides and errors; the run command end to end."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CONFIGS, ROOT

from furuta_rt import config, controllers
from furuta_rt.cli import main


def test_defaults_are_the_paper_values():
    d = config.defaults()
    assert config.model_theta(d) == list(config.THETA_PAPER)
    assert d.model.beta == 100.0
    assert d.controller.fl.to_dict() == {
        "kp": 2.0,
        "delta1": 6.0,
        "delta2": 8.0,
        "allow_untuned": False,
    }
    assert d.controller.pid.to_dict() == {"k_pd": [1.62, 8.1, 0.89, 1.18], "k_i": [0.17, 1.75]}
    assert d.loop.period_s == 0.001 and d.plant.substeps == 10


def test_file_then_override_precedence(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("controller: {kind: pid}\nreference: {omega_rad_s: 2.5}\n")
    cfg = config.load_config(p, ["reference.omega_rad_s=1.5", "controller.fl.kp=3"])
    assert cfg.controller.kind == "pid"  # file beats default
    assert cfg.reference.omega_rad_s == 1.5  # --set beats file
    assert cfg.controller.fl.kp == 3.0
    assert cfg.plant.substeps == 10  # default


@pytest.mark.parametrize(
    "text, path, fragment",
    [
        ("controller: {kindd: fl}", "controller.kindd", "did you mean 'kind'"),
        ("plant: {substeps: 2.5}", "plant.substeps", "an integer >= 1"),
        ("plant: {substeps: 0}", "plant.substeps", ">= 1"),
        ("loop: {period_s: -0.001}", "loop.period_s", ">= 0.0001"),
        ("loop: {period_s: fast}", "loop.period_s", "a finite number"),
        # the kinds the message offers are the registry's (a new unit joins them)
        (
            "controller: {kind: nosuch}",
            "controller.kind",
            "one of " + ", ".join(repr(k) for k in controllers.REGISTRY),
        ),
        ("controller: {pid: {k_pd: [1, 2, 3]}}", "controller.pid.k_pd", "a list of 4"),
        ("loop: {require_realtime: 1}", "loop.require_realtime", "true or false"),
        ("safety: 5", "safety", "a mapping"),
        # values that would not fit the C structs (uint32 ticks, int counts)
        (
            "safety: {max_consecutive_overruns: 99999999999999999999}",
            "safety.max_consecutive_overruns",
            "<= 1e+06",
        ),
        ("safety: {heartbeat_timeout_s: 1.0e+30}", "safety.heartbeat_timeout_s", "<= 60"),
        ("safety: {encoder_stale_s: 1.0e+30}", "safety.encoder_stale_s", "<= 60"),
        ("plant: {counts_per_rev: 4294967296}", "plant.counts_per_rev", "<= 1.67772e+07"),
        ("loop: {cpu: 100000}", "loop.cpu", "<= 4095"),
    ],
)
def test_config_errors_name_the_key_path(text, path, fragment):
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text(text)
    assert ei.value.path == path
    assert fragment in str(ei.value)


@pytest.mark.parametrize(
    "assignment, fragment",
    [
        ("controller.fl.kq=3", "did you mean 'kp'"),
        ("nosuch.key=1", "under (top level)"),
        ("controller.fl=3", "not a section"),
        ("controller.fl.kp", "KEY.PATH=VALUE"),
    ],
)
def test_bad_set_paths(assignment, fragment):
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text("{}", [assignment])
    assert fragment in str(ei.value)


def test_run_prints_the_indexes_and_writes_json_and_log(tmp_path):
    out = tmp_path / "s.json"
    log = tmp_path / "l.npz"
    res = CliRunner().invoke(
        main,
        [
            "run",
            "--config",
            str(CONFIGS / "paper" / "fl-fast.yaml"),
            "--free-run",
            "--set",
            "experiment.duration_s=11",
            "--set",
            "experiment.window_s=[9.97, 11]",
            "--summary-json",
            str(out),
            "--log",
            str(log),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "MAV{e}" in res.output and "RMS{tau}" in res.output and "ISE fit" in res.output
    s = json.loads(out.read_text())
    for k in ("mav_e", "rms_e", "rms_tau", "iae", "ise", "sim_wall_s"):
        assert isinstance(s[k], float)
    assert set(s["iae_fit"]) == {"m", "b"} and set(s["ise_fit"]) == {"m", "b"}
    assert s["window"] == [9.97, 11.0]
    z = np.load(log)
    assert len(z["t"]) == 11001 and "meta" in z.files


def test_run_config_error_exits_2_and_names_the_key(tmp_path):
    res = CliRunner().invoke(
        main,
        [
            "run",
            "--config",
            str(CONFIGS / "paper" / "fl-fast.yaml"),
            "--free-run",
            "--set",
            "plant.substepz=3",
        ],
    )
    assert res.exit_code == 2
    assert "plant.substepz" in res.output and "substeps" in res.output


@pytest.mark.parametrize(
    "assignment, path",
    [
        ("safety.max_consecutive_overruns=99999999999999999999", "safety.max_consecutive_overruns"),
        (f"loop.cpu={(__import__('os').cpu_count() or 1)}", "loop.cpu"),
    ],
)
def test_out_of_range_values_exit_2_without_a_traceback(assignment, path):
    res = CliRunner().invoke(
        main,
        [
            "run",
            "--config",
            str(CONFIGS / "paper" / "fl-fast.yaml"),
            "--free-run",
            "--set",
            assignment,
        ],
    )
    assert res.exit_code == 2, res.output
    assert path in res.output and "Traceback" not in res.output
    assert not isinstance(res.exception, (OverflowError, RuntimeError))


def test_run_missing_config_file_exits_2(tmp_path):
    res = CliRunner().invoke(main, ["run", "--config", str(tmp_path / "nope.yaml"), "--free-run"])
    assert res.exit_code == 2 and "nope.yaml" in res.output


def test_console_script_runs_a_paper_config(tmp_path):
    """The installed entry point, as a user calls it."""
    out = tmp_path / "s.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "run",
            "--config",
            str(CONFIGS / "paper" / "pid-slow.yaml"),
            "--free-run",
            "--summary-json",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(out.read_text())["window"] == [8.71, 15.0]
