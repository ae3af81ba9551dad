"""What a daemon run says: `disarm` during the let-down says so (it said
"disarm: ENGAGED"), and `log summary` of the run does not count the let-down
as engaged time (MAV{e} 2.37 rad over [2, 8] s), says why a window outside
the engagement has no indexes (it printed NaN), and labels the positions."""

from __future__ import annotations

import math
import time

import numpy as np
from daemonhelp import Daemon, Notify, write_cfg

from furuta_rt.core import lib, records
from furuta_rt.study import logstudy


def _segment(n_ctrl: int, n_down: int) -> np.ndarray:
    r = records(n_ctrl + n_down + 5)
    r["t"] = np.arange(len(r)) * 1e-3
    r["state"][: n_ctrl + n_down] = lib.FR_STATE_ENGAGED
    r["flags"][0] = lib.FR_RECF_ENGAGED
    r["flags"][n_ctrl : n_ctrl + n_down] |= lib.FR_RECF_LETDOWN
    r["flags"][n_ctrl + n_down] |= lib.FR_RECF_RESTED
    r["q1"] = math.nan  # the simulated board: measured positions only
    return r


def test_the_let_down_is_not_controlled_time():
    seg = _segment(3000, 2000)
    rec = logstudy.controlled(seg)
    assert len(rec) == 3000 and not np.any(rec["flags"] & lib.FR_RECF_LETDOWN)
    assert logstudy.let_down_s(seg, 1e-3) == 2.0


def test_a_window_outside_the_engagement_is_a_message():
    rec = logstudy.controlled(_segment(3000, 2000))
    note = logstudy.window_note(rec, 2.0, 8.0)
    assert "outside this engagement" in note and "[0, 2.999] s" in note
    assert logstudy.window_note(rec, 1.0, 2.5) == ""
    assert "never engaged" in logstudy.window_note(rec[:0], 1.0, 2.0)


def test_daemon_disarm_and_log_summary_with_a_let_down(tmp_path):
    d = Daemon(
        write_cfg(
            tmp_path,
            arming={"mode": "swing_up"},
            swing_up={"let_down": True},
            velocity={"method": "filtered"},
            plant={"counts_per_rev": 1000, "initial_state": {"q2_rad": math.pi - 0.05}},
            experiment={"window_s": [0.5, 1.5]},
        ),
        Notify(tmp_path),
    )
    try:
        d.cli("arm")
        d.wait_state("ENGAGED", timeout=20)
        end = time.monotonic() + 20
        while d.status()["mode"] != "control" and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(2.0)
        r = d.cli("disarm")
        assert "disarm: ENGAGED, letting the pendulum down" in r.stdout, r.stdout
        d.wait_state("DISARMED", timeout=30)
        run = d.status()["log"]
    finally:
        d.stop()
    r = d.cli("log", "summary", run)
    assert "let-down of" in r.stdout and "not counted" in r.stdout, r.stdout
    assert "(true positions" in r.stdout  # the sim backend has true positions
    r = d.cli("log", "summary", run, "--window", "100", "200")
    assert "no indexes: the window [100, 200] s is outside this engagement" in r.stdout
    assert "nan" not in r.stdout.lower()


def test_no_indexes_of_a_simulated_board_run_are_not_said_true():
    from furuta_rt.engine import experiment

    rec = logstudy.controlled(_segment(1000, 0))  # q1 NaN: the hardware path
    ix = experiment.safe_indexes(rec, 5.0, 8.0)
    assert math.isnan(ix["mav_e"]) and ix["positions"] == "measured"
