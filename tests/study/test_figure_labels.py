"""Pictures a newcomer found wanting, by their data: the sweep heatmap's
colour bar has its unit; Fig. 4's legend sits beside the curves, not on
them."""

from __future__ import annotations

import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt.cli import main
from furuta_rt.study import report, sweep_out

pytest.importorskip("matplotlib")

SPEC = """\
set: {experiment.duration_s: 2.0, experiment.window_s: [1.0, 2.0]}
axes:
  controller.fl.kp: [1.0, 2.0]
  controller.fl.delta1: [4.0, 6.0]
"""


@pytest.fixture
def saved(monkeypatch):
    from matplotlib.figure import Figure

    out = {}
    real = Figure.savefig

    def keep(self, fname, *a, **kw):
        out[str(fname).rsplit("/", 1)[-1]] = self
        return real(self, fname, *a, **kw)

    monkeypatch.setattr(Figure, "savefig", keep)
    return out


def test_colorbar_labels_carry_units():
    assert sweep_out.colorbar_label("mav_e", False) == "mav_e [rad]"
    assert sweep_out.colorbar_label("rms_tau", True) == "rms_tau [N·m] (mean over samples)"
    assert sweep_out.colorbar_label("ise", False) == "ise [rad²·s]"


def test_sweep_heatmap_colorbar_has_the_unit(tmp_path, saved):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    r = CliRunner().invoke(
        main,
        ["sweep", "--config", str(CONFIGS / "paper" / "fl-fast.yaml"), "--spec", str(spec),
         "--out", str(tmp_path / "out"), "--workers", "1", "--quiet"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    fig = saved["heatmap_mav_e.png"]
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert "mav_e [rad]" in labels, labels


def test_fig4_legend_does_not_cover_the_curves(tmp_path, saved):
    runs, _ = report.run_all((1.0, 2.5), duration_s=1.5)
    report.write_figures(runs, tmp_path)
    for name in ("fig4.png", "fig5.png", "fig7.png", "fig8.png"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        fig = saved[name]
        canvas = FigureCanvasAgg(fig)  # the figure was closed after saving
        canvas.draw()
        r = canvas.get_renderer()
        for ax in fig.axes:
            leg = ax.get_legend()
            box, area = leg.get_window_extent(r), ax.get_window_extent(r)
            assert box.x0 >= area.x1 - 1, (name, box, area)  # beside, not over, the plot
            assert box.x1 <= fig.bbox.x1 + 1  # and still inside the picture
