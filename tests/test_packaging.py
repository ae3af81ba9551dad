"""A non-editable install (the one the README's service install makes)
carries what the package reads at run time: the C core, the simulated board
and the shipped configs, so that `furuta-rt report` works outside the
source tree."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile

import pytest
from conftest import ROOT

pytestmark = [pytest.mark.slow]

SKIP = shutil.ignore_patterns(
    ".venv", "build", "dist", "*.egg-info", ".git", "__pycache__", "*.so", ".pytest_cache"
)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=SKIP)  # build in a copy: nothing lands in the checkout
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "-w",
            str(tmp / "dist"),
            str(src),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    (whl,) = (tmp / "dist").glob("furuta_rt-*.whl")
    return whl


def test_the_wheel_holds_the_core_the_board_and_the_configs(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert any(n.startswith("furuta_rt/_core") and n.endswith(".so") for n in names)
    assert any(n.startswith("furuta_rt/_simboard") and n.endswith(".so") for n in names)
    for c in ("fl", "pid", "ot"):
        for w in ("slow", "fast"):
            assert f"furuta_rt/configs/paper/{c}-{w}.yaml" in names
    assert "furuta_rt/configs/rig/s626.yaml" in names


def test_report_runs_from_the_installed_package(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    env = {**os.environ, "PYTHONPATH": str(site)}
    code = (
        "import furuta_rt, sys; from furuta_rt.cli import main; "
        "assert furuta_rt.__file__.startswith(sys.argv[1]), furuta_rt.__file__; "
        "main(['report', '--out', sys.argv[2], '--duration', '1'])"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(site), str(tmp_path / "r")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "r" / "table2.md").is_file() and (tmp_path / "r" / "report.md").is_file()


def test_the_wheel_holds_the_scope_page(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    for f in ("index.html", "scope.js", "uPlot.iife.min.js", "uPlot.min.css", "uPlot.LICENSE"):
        assert f"furuta_rt/scope/static/{f}" in names
    assert "furuta_rt/scope/server.py" in names
