"""Timing you can see (issue 26, item 2), end to end: a real-time run's
summary JSON and its log carry the loop's histograms, and `furuta-rt log
timing RUN` prints and plots them."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from click.testing import CliRunner
from conftest import CONFIGS, ROOT
from runtime.test_exports import logged  # noqa: F401  (fixture)

from furuta_rt import data
from furuta_rt.cli import main

SETS = [
    "experiment.duration_s=1",
    "experiment.window_s=[0.5, 1.0]",
    "loop.require_realtime=false",
    "safety.max_consecutive_overruns=0",
    "safety.heartbeat_timeout_s=2.0",
]


@pytest.mark.rt
def test_summary_and_log_carry_the_histograms_and_log_timing_shows_them(tmp_path):
    summary = tmp_path / "s.json"
    args = [sys.executable, "-m", "furuta_rt", "run", "--config",
            str(CONFIGS / "paper" / "fl-slow.yaml"), "--quiet", "--summary-json", str(summary)]  # fmt: skip
    for s in SETS:
        args += ["--set", s]
    p = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    s = json.loads(summary.read_text())
    t = s["timing"]
    assert set(t) == {"wake_latency_us", "compute_us"}  # the sim backend has no timed I/O
    ticks = s["loop"]["ticks"]
    for key in ("wake_latency_us", "compute_us"):
        h = t[key]
        assert set(h) >= {"edges", "counts", "p50", "p99", "max"}
        assert sum(h["counts"]) == ticks and len(h["edges"]) == len(h["counts"]) + 1
        assert h["edges"] == sorted(h["edges"]) and 0 <= h["p50"] <= h["p99"] <= h["max"]
        assert h["worst"] and h["worst"][0][1] == pytest.approx(h["max"])
    # the exact maximum is the records' (the summary's old percentile line agrees)
    assert t["wake_latency_us"]["max"] == pytest.approx(s["loop"]["wake_latency_us"]["max"])
    # the log: the stop event holds the same histograms
    run = data.open_run(s["run_log"])
    assert run.timing_source == "loop" and run.timing == t
    r = CliRunner().invoke(main, ["log", "timing", s["run_log"], "--out", str(tmp_path / "t.png")])
    assert r.exit_code == 0, r.output
    assert "the loop's histograms" in r.output and "wake_latency (µs)" in r.output
    assert "io_round_trip: none (backend sim does no I/O the loop times)" in r.output
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"
    r = CliRunner().invoke(main, ["log", "timing", s["run_log"], "--json", "--no-plot"])
    assert json.loads(r.output)["compute_us"] == t["compute_us"]


def test_log_timing_says_why_a_run_has_no_io_round_trip(logged):  # noqa: F811
    """The backend unit's timed_io: the sim backend's run has no I/O round
    trip because the sim does no I/O the loop times, and `log timing` says so."""
    r = CliRunner().invoke(main, ["log", "timing", "latest", "--no-plot"])
    assert r.exit_code == 0, r.output
    assert "from the records" in r.output
    assert "io_round_trip: none (backend sim does no I/O the loop times)" in r.output
