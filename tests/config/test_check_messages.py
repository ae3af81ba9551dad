"""`check` on a shipped config: the Coulomb-linearised "A is NOT Hurwitz"
line explains itself (it printed max Re eig = 154 and then "ok"), and a YAML
null is "null", not Python's "None"."""

from __future__ import annotations

from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt.cli import main
from furuta_rt.config.findings import Finding


def test_coulomb_line_says_it_is_informative_and_names_theta7_eff():
    r = CliRunner().invoke(main, ["check", "--config", str(CONFIGS / "paper" / "fl-fast.yaml")])
    assert r.exit_code == 0, r.output
    (line,) = [ln for ln in r.output.splitlines() if ln.startswith("tuning: Coulomb")]
    assert "NOT Hurwitz" in line and "θ5/θ7_eff" in line
    assert "Informative only, not an error" in line and "θ7_eff = 0.8707" in line
    (visc,) = [ln for ln in r.output.splitlines() if ln.startswith("tuning: viscous")]
    assert "Informative" not in visc and "is Hurwitz" in visc


def test_a_null_is_said_null():
    assert Finding("warning", "a.b", None, "x").text == "a.b: got null; allowed: x"
    r = CliRunner().invoke(main, ["check", "--config", str(CONFIGS / "rig" / "s626.yaml")])
    assert "torque_sign: got null" in r.output and "got None" not in r.output
