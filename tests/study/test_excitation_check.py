"""Excitation that cannot identify is refused (issue 21, item 14): a
closed-loop upright fl run gave theta3..theta5 7 % low with 1.1-1.5 %
standard errors and every check "ok".  Refused by the controller its log
names and, whatever the log says, by the data (the torque's share the arm
reference explains, the pendulum's motion); a run that never engaged says
so instead of blaming identify.arm_amplitude_rad."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.cli import main
from furuta_rt.core import trip_name
from furuta_rt.engine import experiment, logs
from furuta_rt.study import excitation, identify

FL_FAST = CONFIGS / "paper" / "fl-fast.yaml"


@pytest.fixture(scope="module")
def upright():
    cfg = config.load_config(FL_FAST, ["plant.counts_per_rev=1000"])
    return cfg, experiment.free_run(cfg).records


def test_a_logged_closed_loop_run_is_refused(upright, tmp_path):
    cfg, recs = upright
    w = logs.create_run(os.environ["LOGS_DIRECTORY"], cfg, logs.header(cfg))
    w.records(recs)
    w.event("stop")
    w.close()
    out = tmp_path / "model.yaml"
    r = CliRunner().invoke(
        main, ["identify", "--config", str(FL_FAST), "--from-log", str(w.path), "--out", str(out)]
    )
    assert r.exit_code == 1, r.output
    assert "closed-loop run of controller fl" in r.output and "no model written" in r.output
    assert not out.exists()


def test_closed_loop_data_is_refused_whatever_the_header_says(upright):
    cfg, recs = upright
    run = identify.run_from_records(recs, "fl (unnamed)", trip_name, 0.5)
    assert run.controller == ""
    with pytest.raises(identify.IdentifyError, match="the arm reference explains"):
        identify.check_run(run, cfg.identify, 1e-3, "fit")


def test_the_excitation_itself_passes():
    cfg = config.load_config(FL_FAST, ["plant.counts_per_rev=1000"])
    run = identify.run_excitation(identify.excitation_config(cfg, 0))
    assert excitation.cannot_identify(run, "fit") is None
    assert excitation.reference_share(run) > 4 * excitation.MIN_REFERENCE_SHARE


def test_too_little_pendulum_motion_is_refused():
    cfg = config.load_config(FL_FAST, ["plant.counts_per_rev=1000"])
    run = identify.run_excitation(identify.excitation_config(cfg, 0))
    still = dataclasses.replace(run, q2=np.pi + 0.02 * np.sin(run.t * 7.0))
    msg = excitation.cannot_identify(still, "fit")
    assert msg is not None and "moves the pendulum" in msg


def test_a_run_that_never_engaged_says_so():
    run = identify.Run(*(np.zeros(0),) * 5, tripped="never engaged", source="x.frlog")
    with pytest.raises(identify.IdentifyError) as e:
        identify.check_run(run, config.defaults().identify, 1e-3, "fit")
    assert "never engaged" in str(e.value) and "arm_amplitude_rad" not in str(e.value)
