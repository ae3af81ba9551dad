"""Everything through the link: `furuta-rt run` on the emulated config
starts the device, runs, stops it, and reports the link in its summary; the
paper's fl-fast through the emulated device (ticks time base, free-run)
tracks as the sim backend does at the same resolution."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np

from furuta_rt.config import replace, schema
from furuta_rt.engine import experiment

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CFG = os.path.join(ROOT, "configs", "rig", "link-emulated.yaml")


def test_run_starts_and_stops_the_device(tmp_path):
    out = tmp_path / "s.json"
    r = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "run", "--config", CFG, "--quiet",
         "--duration", "1.5", "--summary-json", str(out),
         "--set", "backend.link.emulated.time_base=ticks"],  # deterministic plant
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads(out.read_text())
    lk = s["link"]
    assert lk["ident"]["board"] == "furuta-dev-host" and lk["ident"]["protocol"] == 1
    assert lk["sent"] > 1000 and lk["round_trip_us"]["p50"] > 0
    assert lk["missed"] >= 0 and lk["fault"] == "none"
    pid = lk["ident"]["serial"]  # the host port reports its pid as its serial
    try:
        os.kill(pid, 0)
        alive = True
    except ProcessLookupError:
        alive = False
    assert not alive, "the emulated device outlived the run"


def fl_fast(kind: str) -> experiment.RunResult:
    changes = {
        "backend.link.emulated.time_base": "ticks",
        "experiment.duration_s": 6.0,
        "experiment.window_s": [0.97, 6.0],
    }
    if kind == "sim":
        changes["backend.kind"] = "sim"
        changes["plant.counts_per_rev"] = 4096
        changes["plant.tau_max_nm"] = 2.0  # the device's clamp
    cfg = replace(schema.load_config(CFG), changes)
    return experiment.free_run(cfg)


def test_fl_fast_through_the_device_tracks_as_sim():
    link_r, sim_r = fl_fast("link"), fl_fast("sim")
    assert link_r.state == sim_r.state == "COMPLETED"
    a, b = link_r.indexes["mav_e"], sim_r.indexes["mav_e"]
    assert math.isfinite(a) and abs(a - b) <= 0.02 * b, (a, b)
    io = link_r.records["io_ns"]
    # every tick's round trip recorded (the first uses the sample of the open)
    assert io[0] == 0 and (io[1:] > 0).all()
    assert (
        link_r.backend["link"]["missed"] == 0 and link_r.backend["link"]["received"] == len(io) - 1
    )
    assert np.all(sim_r.records["io_ns"] == 0)  # the sim has no link


def test_hw_probe_prints_identity_and_versions():
    r = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "hw", "probe", "--config", CFG, "--seconds", "0.3"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "device: furuta-dev-host" in r.stdout and "firmware 1.0.0" in r.stdout
    assert "protocol 1 (host protocol 1)" in r.stdout and "counts/rev 4096 / 4096" in r.stdout
    assert "zero output, enable off" in r.stdout


def test_hw_probe_names_a_missing_board():
    real = os.path.join(ROOT, "configs", "rig", "link.yaml")
    r = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "hw", "probe", "--config", real, "--seconds", "0.1",
         "--set", "backend.link.device=/nonexistent/ttyACM9"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 1 and "cannot open /nonexistent/ttyACM9" in r.stderr
    assert "Traceback" not in r.stderr


def test_swing_up_through_the_device():
    changes = {
        "backend.link.emulated.time_base": "ticks",
        "backend.link.pendulum_at_start": "hanging",
        "plant.initial_state.q2_rad": math.pi,
        "arming.mode": "swing_up",
        "experiment.duration_s": 3.0,
        "experiment.window_s": [1.0, 3.0],
    }
    cfg = replace(schema.load_config(CFG), changes)
    r = experiment.free_run(cfg)
    assert r.state == "COMPLETED" and r.trip_cause == "none"
    assert (r.records["flags"] & 32).any()  # FR_RECF_CAUGHT: caught upright


def run_fl(inject):
    changes = {
        "backend.link.emulated.time_base": "ticks",
        "backend.link.emulated.inject": inject,
        "velocity.method": "difference",  # eq. (60): the periods show directly
        # (at 4096 counts/rev its noise makes tau_fl trip on q2 after 0.5 s: enough here)
        "experiment.duration_s": 1.2,
        "experiment.window_s": [0.5, 1.2],
    }
    cfg = replace(schema.load_config(CFG), changes)
    return experiment.free_run(cfg)


def test_a_missed_sample_holds_the_estimate_and_the_next_spans_both_periods():
    clean, dropped = run_fl([]), run_fl(["drop@300"])  # the answer to tick 299's command
    rc, rd = clean.records, dropped.records
    (k,) = np.nonzero(rd["io_ns"] < 0)[0]  # the one tick without a new sample
    assert (
        dropped.backend["link"]["missed"] == 1 and (rd["state"][k - 1 : k + 2] == 1).all()
    )  # engaged
    assert rd["q1_m"][k] == rd["q1_m"][k - 1]  # the positions held ...
    assert abs(rc["dq1_est"][k]) > 1.0  # (the arm is moving)
    # ... and the estimate too, not "no motion"; the next sample's difference
    # spans the two periods that passed (eq. 60 over 2T, not T)
    assert rd["dq1_est"][k] == rd["dq1_est"][k - 1]
    T = 1e-3
    two = (rd["q1_m"][k + 1] - rd["q1_m"][k - 1]) / (2 * T)
    assert abs(two) > 1.0 and math.isclose(rd["dq1_est"][k + 1], two, rel_tol=1e-9)
