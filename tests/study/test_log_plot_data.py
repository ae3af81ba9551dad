"""`log plot`'s figure, by its data (not its pixels): q2 leaves a gap at
the +-pi wrap instead of a vertical line, the let-down's ticks are drawn
apart and marked, and an empty index window is noted on the figure."""

from __future__ import annotations

import math

import numpy as np
import pytest

from furuta_rt import config
from furuta_rt.core import lib, records
from furuta_rt.study import logstudy

pytest.importorskip("matplotlib")


def _study(window=(0.5, 1.5)) -> logstudy.Study:
    n, m = 2000, 500
    r = records(n + m)
    r["t"] = np.arange(n + m) * 1e-3
    r["state"] = lib.FR_STATE_ENGAGED
    r["flags"][0] = lib.FR_RECF_ENGAGED
    r["flags"][n:] |= lib.FR_RECF_LETDOWN
    q2 = np.angle(np.exp(1j * (math.pi - 0.3 + 0.6 * r["t"])))  # crosses the wrap at 0.5 s
    r["q2"] = r["q2_m"] = q2
    r["q1"] = r["q1_m"] = 0.1 * np.sin(r["t"])
    cfg = config.validate({})
    rec = logstudy.controlled(r)
    t1, t2 = window
    return logstudy.Study(
        "run", cfg, rec, window, {}, "run.frlog", 1, "disarmed",
        logstudy.window_note(rec, t1, t2), 0.5, logstudy.let_down_ticks(r),
    )  # fmt: skip


def test_break_wraps_puts_a_gap_at_the_jump():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    y = np.array([3.0, 3.1, -3.1, -3.0])
    tt, yy = logstudy.break_wraps(t, y)
    assert np.isnan(yy[2]) and np.isnan(tt[2]) and len(yy) == 5
    assert logstudy.break_wraps(t, np.zeros(4))[1].tolist() == [0.0] * 4


def test_q2_has_no_vertical_line_at_the_wrap_and_the_let_down_is_marked(tmp_path):
    fig = logstudy.figure_runs([_study()])
    q2_ax = fig.axes[1]
    (line,) = [ln for ln in q2_ax.get_lines() if ln.get_label() == "run"]
    y = np.asarray(line.get_ydata(), float)
    ok = ~np.isnan(y)
    steps = np.abs(np.diff(y))
    assert np.nanmax(steps) < 0.1  # no segment joins +pi to -pi
    assert np.isnan(y).sum() == 1 and ok.sum() == 2000
    labels = [h.get_label() for h in fig.axes[0].patches]
    assert "let-down (not indexed)" in labels
    dotted = [ln for ln in q2_ax.get_lines() if ln.get_linestyle() == ":"]
    assert len(dotted) == 1 and np.asarray(dotted[0].get_xdata(), float)[0] == pytest.approx(2.0)
    fig.savefig(tmp_path / "plot.png")


def test_an_empty_window_is_noted_on_the_figure():
    fig = logstudy.figure_runs([_study(window=(5.0, 8.0))])
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert any("outside this engagement" in t for t in texts), texts
