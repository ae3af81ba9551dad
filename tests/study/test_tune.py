"""`furuta-rt tune`: gains within a torque budget, the tuning condition as a
hard constraint, the config snippet, and "nothing in the box" said so."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS, ROOT

from furuta_rt import config
from furuta_rt.cli import main
from furuta_rt.controllers import analysis
from furuta_rt.study import tune as tn

pytest.importorskip(
    "scipy", reason="tune needs scipy (the [cluster] extra) and it is not installed"
)

FL_FAST = str(CONFIGS / "paper" / "fl-fast.yaml")
KEYS = "controller.fl.kp,controller.fl.delta1,controller.fl.delta2"
SHORT = ["--set", "experiment.duration_s=6", "--set", "experiment.window_s=[3.0, 6.0]"]


def kappa2(cfg: config.Config, delta1: float) -> float:
    return analysis.kappa2(config.model_theta(cfg), delta1)


def test_tune_meets_the_budget_and_the_snippet_reproduces_it(tmp_path):
    out = tmp_path / "gains.yaml"
    r = CliRunner().invoke(
        main,
        [
            "tune",
            "--config",
            FL_FAST,
            *SHORT,
            "--budget-rms-tau",
            "0.8",
            "--keys",
            KEYS,
            "--maxiter",
            "3",
            "--popsize",
            "4",
            "--workers",
            "1",
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "tuned: " in r.output and "tuning condition" in r.output
    snippet = yaml.safe_load(out.read_text())
    assert list(snippet) == ["controller"] and set(snippet["controller"]) == {"fl"}
    fl = snippet["controller"]["fl"]
    assert set(fl) == {"kp", "delta1", "delta2"}
    assert fl["delta2"] > kappa2(config.defaults(), fl["delta1"])
    # the snippet merged into the config: a run within the budget
    js = tmp_path / "s.json"
    r = CliRunner().invoke(
        main,
        ["run", "--config", FL_FAST, *SHORT, "--free-run", "--summary-json", str(js)]
        + sum((["--set", f"controller.fl.{k}={v}"] for k, v in fl.items()), []),
    )
    assert r.exit_code == 0, r.output
    s = json.loads(js.read_text())
    assert s["rms_tau"] <= 0.8
    assert f"mav_e = {s['mav_e']:.6g}" in out.read_text()


def test_tuning_condition_is_a_constraint_not_a_suggestion():
    """A box mostly outside Δ2 > κ2: no point that breaks it is run, and the
    answer keeps it."""
    base = config.load_config(FL_FAST, ["experiment.duration_s=4", "experiment.window_s=[2, 4]"])
    res = tn.tune(
        base,
        ["controller.fl.delta1", "controller.fl.delta2"],
        5.0,
        bounds=[(6.0, 14.0), (2.0, 9.0)],
        maxiter=3,
        popsize=5,
        seed=2,
    )
    assert res.best is not None
    d1, d2 = res.best.values["controller.fl.delta1"], res.best.values["controller.fl.delta2"]
    assert d2 > kappa2(base, d1)
    untuned = [
        t
        for t in res.trials
        if not t.values["controller.fl.delta2"] > kappa2(base, t.values["controller.fl.delta1"])
    ]
    assert len(untuned) > 5  # the box really holds such points
    assert all(not t.feasible and "mav_e" not in t.row and "kappa2" in t.why for t in untuned)


def test_no_gains_in_the_box_is_said_with_the_best_found(tmp_path):
    r = CliRunner().invoke(
        main,
        [
            "tune",
            "--config",
            FL_FAST,
            *SHORT,
            "--budget-rms-tau",
            "0.01",
            "--keys",
            "controller.fl.kp",
            "--maxiter",
            "2",
            "--popsize",
            "3",
            "--workers",
            "1",
            "--out",
            str(tmp_path / "g.yaml"),
        ],
    )
    assert r.exit_code == 1
    assert "no point of the box met RMS{tau} <= 0.01" in r.output
    assert "lowest RMS{tau} found" in r.output
    assert not (tmp_path / "g.yaml").exists()


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--keys", "controller.fl.kpp"], "did you mean 'kp'"),
        (["--keys", "controller.kind"], "number-valued"),
        (["--keys", KEYS, "--bounds", "controller.fl.kp=2:1"], "0 < LO < HI"),
        (["--keys", KEYS, "--bounds", "controller.pid.k_i=1:2"], "one of --keys"),
    ],
)
def test_bad_tune_arguments_are_usage_errors(args, fragment):
    r = CliRunner().invoke(main, ["tune", "--config", FL_FAST, "--budget-rms-tau", "0.4", *args])
    assert r.exit_code == 2 and fragment in r.output


def test_snippet_is_nested_yaml_of_the_tuned_keys_only():
    s = tn.snippet(
        ["controller.fl.kp", "velocity.cutoff_hz"],
        {"controller.fl.kp": 3.0, "velocity.cutoff_hz": 12.5},
    )
    assert s == {"controller": {"fl": {"kp": 3.0}}, "velocity": {"cutoff_hz": 12.5}}
    merged = config.validate(s)
    assert merged.controller.fl.kp == 3.0 and not math.isnan(merged.velocity.cutoff_hz)


def test_sigterm_stops_tune_with_its_own_status():
    """SIGTERM (a batch system's) during the search: the generation under way
    is cut short, "interrupted: no answer", exit 143, no traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "tune", "--config", FL_FAST, *SHORT]
        + ["--budget-rms-tau", "0.8", "--keys", KEYS, "--maxiter", "200", "--popsize", "4"]
        + ["--workers", "1"],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    deadline = time.monotonic() + 120
    buf = ""
    while time.monotonic() < deadline:  # a progress line: the search is under way
        line = proc.stderr.readline()
        buf += line
        if "generation" in line or not line:
            break
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    err = buf + err
    assert proc.returncode == 143, err
    assert "interrupted: no answer" in err and "Traceback" not in err
