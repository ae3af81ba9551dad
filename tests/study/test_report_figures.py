"""The report's figures are readable: Fig. 6 one panel per controller, units
on every axis, the index window shaded; report.md embeds them."""

from __future__ import annotations

import pytest

from furuta_rt.study import report


def test_figures_have_units_shaded_windows_and_fig6_one_panel_per_controller(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    saved = {}
    real = Figure.savefig

    def keep(self, fname, *a, **kw):
        saved[str(fname).rsplit("/", 1)[-1]] = self
        return real(self, fname, *a, **kw)

    monkeypatch.setattr(Figure, "savefig", keep)
    runs, _ = report.run_all((1.0, 2.5), duration_s=1.5)
    report.write_figures(runs, tmp_path)
    assert set(saved) == {f"fig{n}.png" for n in range(4, 10)}
    fig6 = [ax for ax in saved["fig6.png"].axes]
    assert len(fig6) == 2 * 3  # two ω rows, one panel per controller
    assert all(len(ax.get_lines()) == 1 for ax in fig6)  # one trace each
    for name, fig in saved.items():
        for ax in fig.axes:
            assert "[" in ax.get_xlabel() and "[" in ax.get_ylabel(), (name, ax.get_title())
            if name != "fig9.png":  # the window is shaded (fig9 spans the window only)
                assert ax.patches, (name, ax.get_title())


def test_report_md_embeds_the_figures(tmp_path):
    pytest.importorskip("matplotlib")
    report.write_report(tmp_path, duration_s=1.5, omegas=(1.0,))
    md = (tmp_path / "report.md").read_text()
    for n in range(4, 10):
        assert f"![Fig. {n}](fig{n}.png)" in md
