"""Output files are checked before any work, never overwritten without
--force, and named as written; a tripped run says so before its indexes;
the summary JSON names what ran; `log ls` has a header; help texts are whole;
runtime failures are messages, not tracebacks."""

from __future__ import annotations

import json
import os
import sys

import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.cli import main
from furuta_rt.engine import experiment, logs

FL_FAST = str(CONFIGS / "paper" / "fl-fast.yaml")
SHORT = ["--set", "experiment.duration_s=1", "--set", "experiment.window_s=[0.5, 1]"]


def invoke(*args: str):
    return CliRunner().invoke(main, list(args))


@pytest.fixture
def a_run_log():
    cfg = config.load_config(FL_FAST, SHORT[1::2])
    res = experiment.free_run(cfg)
    w = logs.create_run(os.environ["LOGS_DIRECTORY"], cfg, logs.header(cfg))
    w.records(res.records)
    w.event("stop")
    w.close()
    return w.path


def test_log_dump_refuses_to_overwrite_without_force(a_run_log, tmp_path):
    out = tmp_path / "keep.csv"
    out.write_text("precious")
    res = invoke("log", "dump", "latest", "--out", str(out))
    assert res.exit_code == 2 and "--force" in res.output and out.read_text() == "precious"
    res = invoke("log", "dump", "latest", "--out", str(out), "--force")
    assert res.exit_code == 0 and _data(out.read_text()).startswith("tick")


def test_log_dump_names_the_npz_as_written_and_checks_the_directory(a_run_log, tmp_path):
    res = invoke("log", "dump", "latest", "--format", "npz", "--out", str(tmp_path / "keep2"))
    assert res.exit_code == 0 and (tmp_path / "keep2.npz").is_file()
    assert f"-> {tmp_path / 'keep2.npz'}" in res.output
    res = invoke("log", "dump", "latest", "--out", "/nonexistent/x.csv")
    assert res.exit_code == 2 and "does not exist" in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


def test_run_checks_its_outputs_before_the_run(tmp_path):
    res = invoke(
        "run", "--free-run", "--config", FL_FAST, *SHORT, "--summary-json", "/nonexistent/s.json"
    )
    assert res.exit_code == 2 and "does not exist" in res.output
    assert "indexes" not in res.output  # refused before any work
    s = tmp_path / "s.json"
    s.write_text("{}")
    res = invoke("run", "--free-run", "--config", FL_FAST, *SHORT, "--summary-json", str(s))
    assert res.exit_code == 2 and "--force" in res.output and s.read_text() == "{}"


def test_report_out_is_checked_first():
    res = invoke("report", "--out", "/proc/nope", "--duration", "0.1")
    assert res.exit_code == 2 and "/proc/nope" in res.output
    assert not isinstance(res.exception, OSError)


def test_report_does_not_write_into_a_directory_with_files_without_force(tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "table2.md").write_text("mine")
    for extra in ((), ("--config", FL_FAST)):
        res = invoke("report", "--out", str(out), *extra)
        assert res.exit_code == 2 and "--force" in res.output, res.output
        assert (out / "table2.md").read_text() == "mine"  # refused before any work
    res = invoke("report", "--out", str(out), "--duration", "0.1", "--force")
    assert res.exit_code == 0, res.output
    assert (out / "table2.md").read_text() != "mine"


def test_the_summary_names_controller_config_and_state(tmp_path):
    s = tmp_path / "s.json"
    res = invoke("run", "--free-run", "--config", FL_FAST, *SHORT, "--summary-json", str(s))
    assert res.exit_code == 0, res.output
    j = json.loads(s.read_text())
    assert j["state"] == "COMPLETED" and j["controller"] == "fl"
    assert j["config"]["path"] == str((CONFIGS / "paper" / "fl-fast.yaml").resolve())
    assert len(j["config"]["sha256"]) == 64 and j["config"]["sets"] == SHORT[1::2]
    assert "run_log" in j


def test_a_tripped_run_is_marked_before_its_indexes(tmp_path):
    s = tmp_path / "s.json"
    res = invoke(
        "run",
        "--free-run",
        "--config",
        FL_FAST,
        *SHORT,
        "--set",
        "safety.q1_limit_rad=1.2",
        "--set",
        "reference.amplitude_rad=1.1",
        "--set",
        "controller.fl.kp=50",
        "--summary-json",
        str(s),
    )
    assert res.exit_code == 3, res.output
    j = json.loads(s.read_text())
    assert j["state"] == "TRIPPED" and j["trip_cause"] != "none"
    assert "TRIPPED" in res.output.split("indexes over")[1].splitlines()[0]
    assert "(tripped)" in res.output


def test_run_duration_moves_the_window():
    cfg = config.load_config(FL_FAST)
    assert cfg.experiment.window_s == (9.97, 15.0)
    res = invoke("run", "--free-run", "--config", FL_FAST, "--duration", "12")
    assert res.exit_code == 0, res.output
    assert "indexes over [6.97, 12] s" in res.output


def test_log_ls_has_a_header_and_aligned_columns(a_run_log):
    res = invoke("log", "ls")
    lines = res.output.splitlines()
    assert lines[0].split() == list(logs.SUMMARY_COLUMNS)
    assert lines[1].index("  fl  ") + 2 == lines[0].index("CTRL")


def test_help_texts_are_whole():
    top = invoke("--help").output
    assert "design    Controller design from the model: PID gains by pole placement." in top
    assert "..." not in top.split("Commands:")[1]
    for group in (["log"], ["sim"], ["hw"], ["design"], ["config"]):
        listing = invoke(*group, "--help").output.split("Commands:")[1]
        assert "..." not in listing, (group, listing)
        assert all(line.rstrip().endswith(".") for line in listing.strip().splitlines()), listing
    dump = invoke("log", "dump", "--help").output
    assert "[RUN]" in dump and "csv (a header row" in dump


def test_a_warning_is_said_once(tmp_path):
    res = invoke("run", "--free-run", "--config", FL_FAST, *SHORT, "--set", "safety.tau_max_nm=20")
    assert "warning: safety.tau_max_nm" in res.output and "warning: warning" not in res.output


def test_config_show_merges_file_and_set():
    res = invoke(
        "config", "show", "--config", FL_FAST, "--set", "controller.fl.kp=1e1", "controller.fl"
    )
    assert res.exit_code == 0 and "kp: 10.0" in res.output


@pytest.mark.skipif(sys.platform != "linux", reason="Linux paths")
def test_runtime_failures_are_messages(tmp_path, monkeypatch):
    f = tmp_path / "a-file"
    f.write_text("")
    monkeypatch.setenv("RUNTIME_DIRECTORY", str(f))  # a file, not a directory
    res = invoke("daemon", "--config", FL_FAST, "--set", "loop.require_realtime=false")
    assert res.exit_code == 1 and "could not start" in res.output, res.output
    assert isinstance(res.exception, SystemExit)
    monkeypatch.setenv("RUNTIME_DIRECTORY", str(tmp_path / "run"))
    monkeypatch.setenv("LOGS_DIRECTORY", "/proc/nope")
    res = invoke("run", "--config", FL_FAST, *SHORT, "--set", "loop.require_realtime=false")
    assert res.exit_code == 1 and "could not start" in res.output, res.output


def test_a_backend_that_does_not_open_is_a_message():
    res = invoke(
        "run",
        "--config",
        str(CONFIGS / "rig" / "s626-simulated.yaml"),
        *SHORT,
        "--set",
        "backend.s626.library=/nonexistent/libcomedi.so.0",
        "--set",
        "loop.require_realtime=false",
    )
    assert res.exit_code == 1 and "could not start" in res.output, res.output
    assert isinstance(res.exception, SystemExit)


def test_a_log_whose_header_cannot_be_written_is_not_left_behind(tmp_path, monkeypatch):
    """A full disk when the run log starts: an error, and no 0-byte log."""
    import errno

    real_fdopen = os.fdopen

    class Full:
        def __init__(self, f):
            self.f = f

        def write(self, b):
            raise OSError(errno.ENOSPC, "No space left on device")

        def close(self):
            self.f.close()

    monkeypatch.setattr(logs.os, "fdopen", lambda *a, **k: Full(real_fdopen(*a, **k)))
    cfg = config.defaults()
    with pytest.raises(OSError):
        logs.create_run(tmp_path, cfg, logs.header(cfg))
    assert list(tmp_path.iterdir()) == []


def test_the_daemon_log_format_plain_for_journald_timestamped_on_a_terminal(monkeypatch):
    import io
    import logging

    from furuta_rt.cli import run as runcmd
    from furuta_rt.runtime import daemon as dmod

    for tty, journal, stamped in ((False, "", False), (True, "8:123", False), (True, "", True)):
        buf = io.StringIO()
        buf.isatty = lambda t=tty: t  # type: ignore[method-assign]
        monkeypatch.setattr(sys, "stderr", buf)
        monkeypatch.setenv("JOURNAL_STREAM", journal)
        dmod.log.handlers.clear()
        runcmd.setup_logging()
        dmod.log.warning("TRIPPED: q2_limit")
        line = buf.getvalue().strip()
        assert line.endswith("WARNING: TRIPPED: q2_limit")
        assert line.startswith("WARNING") is not stamped, line
    dmod.log.handlers.clear()
    logging.getLogger("furuta_rt.daemon").propagate = True


def test_design_write_keeps_yaml12_numbers(tmp_path):
    p = tmp_path / "pid.yaml"
    p.write_text("controller: {kind: pid}\nloop: {period_s: 1e-3}\n")
    res = invoke("design", "pid", "--poles", "-7", "-5", "-5+5j", "-5-5j", "--write", str(p))
    assert res.exit_code == 0, res.output
    cfg = config.load_config(p)
    assert cfg.loop.period_s == 0.001 and len(cfg.controller.pid.k_pd) == 4


def test_config_show_reads_back_as_the_same_config(tmp_path):
    for name in ("paper/fl-fast.yaml", "paper/pid-slow.yaml", "rig/s626-simulated.yaml"):
        res = invoke(
            "config", "show", "--config", str(CONFIGS / name), "--set", "loop.period_s=1e-3"
        )
        assert res.exit_code == 0, res.output
        p = tmp_path / "merged.yaml"
        p.write_text(res.output)
        assert config.load_config(p) == config.load_config(CONFIGS / name, ["loop.period_s=1e-3"])


def _data(csv_text: str) -> str:
    """The CSV without its leading # metadata and units lines."""
    return "".join(ln for ln in csv_text.splitlines(keepends=True) if not ln.startswith("#"))
