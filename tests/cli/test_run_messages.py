"""`run` says what it waits for, and a run stopped before it engaged says
"never engaged" and exits non-zero (it printed a table of NaN indexes and
exited 0)."""

from __future__ import annotations

import io
import math
import signal
import subprocess
import sys
import time

from conftest import CONFIGS, ROOT, cli_env

from furuta_rt import config
from furuta_rt.cli.run import EXIT_NEVER_ENGAGED
from furuta_rt.core import lib, records
from furuta_rt.runtime.realtime import StatusLine, catch_text

FL_FAST = CONFIGS / "paper" / "fl-fast.yaml"


def test_the_status_line_of_an_armed_run_names_the_window_and_q2():
    cfg = config.load_config(FL_FAST)
    out = io.StringIO()
    line = StatusLine(out, waiting_for=catch_text(cfg))
    rec = records(1)[0]
    rec["state"], rec["q2_m"] = lib.FR_STATE_IDLE, math.pi
    line.update(rec, 0, 0.0, force=True)  # idle, but the tick does not wait: no claim
    assert "waiting" not in out.getvalue()
    rec["flags"] = lib.FR_RECF_CATCHING  # the tick waits for the catch
    line.update(rec, 0, 0.0, force=True)
    text = out.getvalue()
    assert "waiting for the catch: |q2| <= 0.05 rad" in text and "q2 +3.142 rad" in text
    rec["flags"] = lib.FR_RECF_CATCH_TIMEOUT  # it gave up
    line.update(rec, 0, 0.0, force=True)
    assert "waiting" not in out.getvalue().split("\r")[-1]
    rec["state"] = lib.FR_STATE_ENGAGED
    line.update(rec, 0, 0.0, force=True)
    assert out.getvalue().splitlines()[-1].count("t ") and "tau" in out.getvalue()


def test_swing_up_waits_for_no_catch():
    cfg = config.load_config(FL_FAST, ["arming.mode=swing_up"])
    assert catch_text(cfg) is None


def test_ctrl_c_before_engaging_says_never_engaged_and_exits_non_zero():
    p = subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "run", "--config", str(FL_FAST),
         "--set", f"plant.initial_state.q2_rad={math.pi}", "--set", "loop.require_realtime=false"],
        cwd=ROOT, env=cli_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        end = time.monotonic() + 60
        # wait for the "armed: waiting for" line before the signal
        err_lines = []
        while time.monotonic() < end:
            ln = p.stderr.readline()
            err_lines.append(ln)
            if "armed: waiting for the catch" in ln or not ln:
                break
        time.sleep(0.5)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    err = "".join(err_lines) + err
    assert p.returncode == EXIT_NEVER_ENGAGED, out + err
    assert "never engaged" in err and "|q2| <= 0.05 rad" in err
    assert "MAV{e}" not in out  # no table of NaN indexes


# ---- identify: progress of its real-time runs, stalls said -----------------------


def test_identify_real_time_progress_is_whole_lines_every_5_s():
    from furuta_rt.runtime.realtime import LineProgress

    out = io.StringIO()
    p = LineProgress(out, "excitation run", 20.0)
    rec = records(1)[0]
    rec["state"] = lib.FR_STATE_ENGAGED
    for k in range(0, 20001, 10):
        rec["t"] = k * 1e-3
        p.update(rec, 0, 0.0)
    lines = out.getvalue().splitlines()
    assert [ln.split(",")[0] for ln in lines] == [
        f"  excitation run: t {t:.1f} of 20 s" for t in (5, 10, 15, 20)
    ]


def test_identify_says_the_stalls_of_its_runs():
    from furuta_rt.cli.commission import stall_lines

    runs = {
        "fit": {"stalls": 0, "missed_periods": 0},
        "validation": {"stalls": 3, "missed_periods": 41},
    }
    (line,) = stall_lines(runs)
    assert line.startswith("validation run: 3 stalls of the loop, 41 missed periods")
