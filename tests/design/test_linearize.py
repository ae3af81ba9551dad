"""The linearisation against the numpy model's finite differences, and its
ZOH discretisation against python-control's c2d and scipy's to 1e-9; the
CLI's three formats load as what they say."""

from __future__ import annotations

import json
import math
import runpy

import control
import numpy as np
import pytest
import scipy.io
from click.testing import CliRunner
from conftest import CONFIGS
from oracle import npref_design as ref

from furuta_rt.cli import main
from furuta_rt.controllers import linearize as lin

TH = [0.0619, 0.0149, 0.0185, 0.0131, 0.5076, 0.0083, 0.0007, 0.0188, 0.0087]


@pytest.mark.parametrize("at", ["upright", "hanging"])
@pytest.mark.parametrize("friction", ["none", "viscous", "full"])
def test_continuous_matches_numpy_model(at, friction):
    th = list(TH)
    if friction == "none":
        th[5:9] = [0.0] * 4
    elif friction == "viscous":
        th[7:9] = [0.0, 0.0]
    A, B = lin.continuous(TH, 100.0, at, friction)
    Ar, Br = ref.jacobian(th, 100.0, lin.OPERATING_POINTS[at])
    assert np.abs(A - Ar).max() < 1e-6 * max(1.0, np.abs(A).max())
    assert np.abs(B - Br).max() < 1e-6 * max(1.0, np.abs(B).max())


@pytest.mark.parametrize("at", ["upright", "hanging"])
@pytest.mark.parametrize("T", [1e-3, 2e-4, 0.02])
def test_zoh_matches_control_and_scipy(at, T):
    L = lin.linearize(TH, 100.0, T, at)
    for Ad, Bd in (ref.c2d_control(L.A, L.B, T), ref.c2d_scipy(L.A, L.B, T)):
        assert np.abs(L.Ad - Ad).max() < 1e-9
        assert np.abs(L.Bd - Bd).max() < 1e-9
    assert L.fd_max_abs_diff < 1e-6


def test_upright_is_unstable_hanging_is_not():
    up = np.linalg.eigvals(lin.continuous(TH, 100.0, "upright")[0]).real.max()
    down = np.linalg.eigvals(lin.continuous(TH, 100.0, "hanging")[0]).real.max()
    assert up > 1.0 and down <= 1e-12


def test_cli_formats(tmp_path):
    cfg = str(CONFIGS / "paper" / "fl-fast.yaml")
    r = CliRunner()
    for fmt, name in (("json", "l.json"), ("mat", "l.mat"), ("python-control", "l.py")):
        res = r.invoke(
            main,
            [
                "model",
                "linearize",
                "--config",
                cfg,
                "--format",
                fmt,
                "--out",
                str(tmp_path / name),
                "--set",
                "loop.period_s=0.002",
            ],
        )
        assert res.exit_code == 0, res.output
    d = json.loads((tmp_path / "l.json").read_text())
    assert {"A", "B", "Ad", "Bd", "x0", "period_s", "theta"} <= set(d)
    assert d["period_s"] == 0.002 and d["theta"] == TH and d["x0"] == [0.0, 0.0, 0.0, 0.0]
    Ad, Bd = ref.c2d_control(np.array(d["A"]), np.array(d["B"]), 0.002)
    assert np.abs(np.array(d["Ad"]) - Ad).max() < 1e-9
    assert np.abs(np.array(d["Bd"]) - Bd).max() < 1e-9
    m = scipy.io.loadmat(str(tmp_path / "l.mat"))
    assert np.abs(m["Ad"] - np.array(d["Ad"])).max() == 0.0
    ns = runpy.run_path(str(tmp_path / "l.py"))
    assert isinstance(ns["sys_d"], control.StateSpace) and ns["sys_d"].dt == 0.002
    assert np.abs(np.asarray(ns["sys_c"].A) - np.array(d["A"])).max() == 0.0
    # hanging: the operating point says so
    res = r.invoke(
        main,
        [
            "model",
            "linearize",
            "--config",
            cfg,
            "--at",
            "hanging",
            "--out",
            str(tmp_path / "h.json"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "h.json").read_text())["x0"][1] == pytest.approx(math.pi)


def test_cli_refuses_to_overwrite(tmp_path):
    out = tmp_path / "l.json"
    out.write_text("keep")
    res = CliRunner().invoke(
        main,
        [
            "model",
            "linearize",
            "--config",
            str(CONFIGS / "paper" / "fl-fast.yaml"),
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 2 and "--force" in res.output and out.read_text() == "keep"
