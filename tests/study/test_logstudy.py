"""One's own runs: log summary (the paper's indexes per engagement, equal to
what `run` printed), log plot, log compare, report --config / --from-logs."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest
from click.testing import CliRunner
from conftest import CONFIGS, ROOT, rel_close
from runtime.test_exports import logged  # noqa: F401  (fixture: a log of two engagements)

from furuta_rt.cli import main
from furuta_rt.engine import logs, metrics

RT_SETS = [
    "experiment.duration_s=2",
    "experiment.window_s=[1.0, 2.0]",
    "loop.require_realtime=false",
    "safety.max_consecutive_overruns=0",
    "safety.heartbeat_timeout_s=2.0",
    "safety.jump_limit_rad=0",
    "safety.dq1_limit_rad_s=0",
    "safety.dq2_limit_rad_s=0",
]
KEYS = ("mav_e", "rms_e", "rms_tau", "iae", "ise")


def test_log_summary_equals_what_run_printed(tmp_path):
    summary = tmp_path / "s.json"
    args = [
        sys.executable,
        "-m",
        "furuta_rt",
        "run",
        "--config",
        str(CONFIGS / "paper" / "fl-slow.yaml"),
        "--quiet",
        "--summary-json",
        str(summary),
    ]
    for s in RT_SETS:
        args += ["--set", s]
    proc = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    ran = json.loads(summary.read_text())
    r = CliRunner().invoke(main, ["log", "summary", "latest", "--json"])
    assert r.exit_code == 0, r.output
    (got,) = json.loads(r.output)
    assert got["engagement"] == 1 and got["window"] == [1.0, 2.0]
    for k in KEYS:
        assert rel_close(got[k], ran[k]), (k, got[k], ran[k])
    for k in ("m", "b"):
        assert rel_close(got["iae_fit"][k], ran["iae_fit"][k])
        assert rel_close(got["ise_fit"][k], ran["ise_fit"][k])
    # the text form prints the same numbers as run's
    text = CliRunner().invoke(main, ["log", "summary", "latest"]).output
    run_lines = [
        ln
        for ln in proc.stdout.splitlines()
        if ln.startswith("  MAV") or ln.startswith("  RMS") or ln.startswith("  I")
    ]
    assert run_lines and all(ln in text for ln in run_lines)


def test_summary_is_per_engagement_over_the_window_given(logged):  # noqa: F811
    cfg, recs = logged
    r = CliRunner().invoke(main, ["log", "summary", "latest", "--json", "--window", "0.2", "0.9"])
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert [x["engagement"] for x in rows] == [1, 2]
    assert rows[1]["end"] == "tripped: q2_limit"
    for row, sl in zip(rows, logs.engagements(recs)):
        seg = recs[sl]
        ix = metrics.run_indexes(seg[seg["state"] == 1], 0.2, 0.9)
        for k in KEYS:
            assert rel_close(row[k], ix[k])
    one = json.loads(
        CliRunner()
        .invoke(main, ["log", "summary", "latest", "--json", "--engagement", "-1"])
        .output
    )
    assert len(one) == 1 and one[0]["engagement"] == 2 and one[0]["window"] == [0.5, 1.0]


def test_plot_and_compare(logged, tmp_path):  # noqa: F811
    pytest.importorskip("matplotlib")
    png = tmp_path / "one.png"
    r = CliRunner().invoke(main, ["log", "plot", "latest", "--out", str(png)])
    assert r.exit_code == 0, r.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
    both = tmp_path / "both.png"
    r = CliRunner().invoke(
        main, ["log", "compare", "latest", "latest", "--engagement", "2", "--out", str(both)]
    )
    assert r.exit_code == 0, r.output
    assert "MAV{e} [rad]" in r.output and r.output.count("run-20260201-000000-fl") >= 2
    assert both.stat().st_size > 20000
    r = CliRunner().invoke(main, ["log", "plot", "latest", "--engagement", "3"])
    assert r.exit_code == 1 and "has 2" in r.output


def test_report_for_ones_own_configs_and_logs(logged, tmp_path):  # noqa: F811
    pytest.importorskip("matplotlib")
    cfg_file = tmp_path / "mine.yaml"
    text = (CONFIGS / "paper" / "pid-slow.yaml").read_text()
    text = re.sub(r"(?ms)^experiment:\n(?:[ #].*?\n|\n)*", "", text)  # one experiment: section
    cfg_file.write_text(text + "\nexperiment:\n  duration_s: 2\n  window_s: [1.0, 2.0]\n")
    out = tmp_path / "rep"
    r = CliRunner().invoke(
        main, ["report", "--out", str(out), "--config", str(cfg_file), "--from-logs", "latest"]
    )
    assert r.exit_code == 0, r.output
    t2 = json.loads((out / "table2.json").read_text())
    assert [x["run"] for x in t2] == [
        "mine",
        "run-20260201-000000-fl #1",
        "run-20260201-000000-fl #2",
    ]
    assert t2[0]["controller"] == "pid" and t2[0]["mav_e"] > 0
    md = (out / "report.md").read_text()
    for n in range(4, 10):
        assert f"(fig{n}.png)" in md and (out / f"fig{n}.png").stat().st_size > 10000
    assert "| mine | pid |" in (out / "table2.md").read_text()
