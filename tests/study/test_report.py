"""The paper report (furuta_rt.report) on short runs, and the design/report commands."""

from __future__ import annotations

import json
from pathlib import Path

import click
import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.cli.design import design, spread_poles
from furuta_rt.cli.design import report as report_cmd
from furuta_rt.controllers import analysis
from furuta_rt.study import report

pytestmark = [pytest.mark.slow]

TABLES = ("table2.md", "table2.json", "table3.md", "table3.json", "analysis.json", "report.md")
FIGURES = tuple(f"fig{i}.png" for i in range(4, 10))


@pytest.fixture(scope="module")
def short_report(tmp_path_factory):
    """A 3 s report without figures (whether or not matplotlib is installed)."""
    out = tmp_path_factory.mktemp("report")
    mp = pytest.MonkeyPatch()
    mp.setattr(report, "_have_matplotlib", lambda: False)
    try:
        paths = report.write_report(out, duration_s=3.0)
    finally:
        mp.undo()
    return out, paths


def test_short_report_writes_every_table(short_report):
    out, paths = short_report
    assert set(paths) == set(TABLES)
    for name in TABLES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    assert not any((out / f).exists() for f in FIGURES)
    text = (out / "report.md").read_text()
    assert "Figures skipped: matplotlib is not installed" in text
    assert "shorter than the paper's 15 s" in text


def test_table2_holds_sim_and_paper_side_by_side(short_report):
    out, _ = short_report
    t2 = json.loads((out / "table2.json").read_text())
    assert set(t2) == {"omega=1", "omega=2.5"}
    for key, block in t2.items():
        assert block["window_s"] == [0.0, 3.0]  # window length kept, shrunk to fit 3 s
        for c in report.CONTROLLERS:
            for k in ("mav_e", "rms_e", "rms_tau"):
                assert block["sim"][c][k] > 0
                assert block["sim_exact_encoders"][c][k] > 0
        sim = block["sim"]
        for c in ("ot", "fl"):  # improvement over tau_pid as the paper computes it
            for k in ("mav_e", "rms_e", "rms_tau"):
                assert block["sim_improvement_pct"][c][k] == pytest.approx(
                    (sim["pid"][k] - sim[c][k]) / sim["pid"][k] * 100
                )
    assert t2["omega=1"]["paper"]["fl"] == {"mav_e": 0.0656, "rms_e": 0.0567, "rms_tau": 0.1151}
    assert t2["omega=2.5"]["paper_improvement_pct_printed"]["fl"]["rms_tau"] == 25.29
    for block in t2.values():  # the paper's percentages are (pid - x)/pid·100 of its indexes
        for c in ("ot", "fl"):
            for k in ("mav_e", "rms_e", "rms_tau"):
                assert block["paper_improvement_pct_recomputed"][c][k] == pytest.approx(
                    block["paper_improvement_pct_printed"][c][k], abs=0.05
                )
    md = (out / "table2.md").read_text()
    assert "0.1341" in md and "35.55%" in md and "exact encoders" in md


def test_table3_keeps_the_lost_entry_null(short_report):
    out, _ = short_report
    t3 = json.loads((out / "table3.json").read_text())
    assert t3["omega=2.5"]["paper"]["fl"]["iae"] is None
    assert t3["omega=2.5"]["paper"]["fl"]["iae_m"] == 0.3683
    assert t3["omega=1"]["paper"]["pid"] == {
        "iae": 0.8428,
        "iae_m": 0.1361,
        "iae_b": -1.2436,
        "ise": 0.1240,
        "ise_m": 0.0200,
        "ise_b": -0.1881,
    }
    implied = t3["omega=2.5"]["paper_implied_by_table2"]["fl"]["iae"]
    assert implied == pytest.approx(0.3626 * (15 - 9.97))
    t2 = json.loads((out / "table2.json").read_text())
    for om in ("omega=1", "omega=2.5"):
        t1, t2_ = t3[om]["window_s"]
        for c in report.CONTROLLERS:  # IAE(t2) = MAV (t2 - t1), ISE(t2) = RMS{e}^2 (t2 - t1)
            assert t3[om]["sim"][c]["iae"] == pytest.approx(t2[om]["sim"][c]["mav_e"] * (t2_ - t1))
            assert t3[om]["sim"][c]["ise"] == pytest.approx(
                t2[om]["sim"][c]["rms_e"] ** 2 * (t2_ - t1)
            )
    assert "—" in (out / "table3.md").read_text()


def test_report_text_is_made_of_the_computed_numbers(short_report):
    out, _ = short_report
    text = (out / "report.md").read_text()
    t2 = json.loads((out / "table2.json").read_text())
    an = json.loads((out / "analysis.json").read_text())
    assert f"{t2['omega=1']['sim']['fl']['mav_e']:.4f}" in text
    assert f"{t2['omega=2.5']['sim_exact_encoders']['fl']['rms_tau']:.4f}" in text
    assert f"κ2 = {an['analysis']['tuning_checks']['fl']['kappa2']:.4f}" in text
    assert "closest to the paper's gains: 'viscous'" in text
    for om, parts in an["torque_parts"].items():
        for c, p in parts.items():
            assert p["rms_tau"] > 0 and p["rms_noise_through_gains"] > 0
            assert (p["rms_noise_through_coulomb"] is None) == (c == "pid")


def test_shrink_window():
    assert report.shrink_window([8.71, 15.0], 15.0) == [8.71, 15.0]
    assert report.shrink_window([8.71, 15.0], 10.0) == pytest.approx([3.71, 10.0])
    assert report.shrink_window([8.71, 15.0], 3.0) == [0.0, 3.0]
    with pytest.raises(ValueError):
        report.paper_config("fl", 2.0)


def test_figures_are_written_with_matplotlib(tmp_path):
    pytest.importorskip("matplotlib")
    paths = report.write_report(tmp_path, duration_s=1.5, omegas=(1.0,))
    for name in FIGURES:
        assert name in paths
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    assert "Figures: fig4.png" in (tmp_path / "report.md").read_text()


# --------------------------------------------------------------------------
# The commands, registered in a tiny group as the maintainer registers them
# --------------------------------------------------------------------------


@click.group()
def cli() -> None:
    """test group"""


cli.add_command(design)
cli.add_command(report_cmd)

POLES = ["--poles", "-7", "-5", "-5+5j", "-5-5j"]


def test_design_pid_poles_as_written():
    res = CliRunner().invoke(cli, ["design", "pid", *POLES, "--json"])
    assert res.exit_code == 0, res.output
    k = json.loads(res.output)["K_PD"]
    assert k == pytest.approx(
        list(analysis.place_pid([-7, -5, -5 + 5j, -5 - 5j], config.THETA_PAPER))
    )
    assert [round(v, 2) for v in k] == [1.62, 8.07, 0.89, 1.18]
    res = CliRunner().invoke(cli, ["design", "pid", "--friction", "none", *POLES])
    assert res.exit_code == 0 and "K_PD" in res.output and "0.877" in res.output


@pytest.mark.parametrize(
    "args",
    [
        ["--poles", "-7", "-5", "-5+5j", "-5-4j"],  # not a conjugate pair
        ["--poles", "-7", "-5", "-5+5j"],  # 3 poles
        ["--poles", "-7", "-5", "-4", "-3", "-2"],  # 5 poles
        ["--poles", "--json"],  # none
        [],  # --poles missing
    ],
)
def test_design_pid_usage_errors(args):
    res = CliRunner().invoke(cli, ["design", "pid", *args])
    assert res.exit_code == 2, res.output


def test_spread_poles_stops_at_the_next_option():
    assert spread_poles(["--poles", "-7", "-5+5j", "--json", "x"]) == [
        "--poles=-7",
        "--poles=-5+5j",
        "--json",
        "x",
    ]


def test_design_pid_write_keeps_the_rest_of_the_config(tmp_path):
    path = tmp_path / "pid.yaml"
    path.write_text((CONFIGS / "paper" / "pid-slow.yaml").read_text())
    before = yaml.safe_load(path.read_text())
    res = CliRunner().invoke(cli, ["design", "pid", *POLES, "--write", str(path)])
    assert res.exit_code == 0, res.output
    after = yaml.safe_load(path.read_text())
    k = after["controller"]["pid"].pop("k_pd")
    assert k == pytest.approx([1.61568, 8.06879, 0.887612, 1.17761], rel=1e-5)
    before["controller"]["pid"].pop("k_pd")
    assert after == before
    cfg = config.load_config(path)
    assert list(cfg.controller.pid.k_pd) == k
    eig = analysis.closed_loop_eigenvalues(config.model_theta(cfg), k)
    assert max(e.real for e in eig) < -4.99


def test_report_command(tmp_path):
    res = CliRunner().invoke(cli, ["report", "--out", str(tmp_path / "r"), "--duration", "1"])
    assert res.exit_code == 0, res.output
    printed = [Path(line) for line in res.output.splitlines() if line.startswith(str(tmp_path))]
    assert {p.name for p in printed} >= set(TABLES)
    assert all(p.is_file() for p in printed)
