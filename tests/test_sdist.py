"""The sdist builds, carries what a build from it needs (the C core's and
the simulated board's headers, the configs, LICENSE, the docs), and installs:
the installed package imports, checks a shipped config and free-runs."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import tarfile

import pytest
from conftest import ROOT

pytestmark = [pytest.mark.slow]

SKIP = shutil.ignore_patterns(
    ".venv", "build", "dist", "*.egg-info", ".git", "__pycache__", "*.so", ".pytest_cache"
)


@pytest.fixture(scope="module")
def sdist(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sdist")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=SKIP)  # nothing lands in the checkout
    if importlib.util.find_spec("build") is not None:  # the test extra has it
        # isolated, as a user builds it: the build requirements of pyproject.toml
        cmd = [sys.executable, "-m", "build", "--sdist", "-o", str(tmp / "dist"), str(src)]
    else:  # pragma: no cover - without the test extra
        cmd = [sys.executable, "setup.py", "-q", "sdist", "-d", str(tmp / "dist")]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=src, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (sd,) = (tmp / "dist").glob("furuta_rt-*.tar.gz")
    return sd


def test_the_sdist_carries_headers_license_configs_and_docs(sdist):
    names = {n.split("/", 1)[1] for n in tarfile.open(sdist).getnames() if "/" in n}
    for need in (
        "csrc/furuta.h",
        "csrc/simboard/simboard.h",
        "LICENSE",
        "README.md",
        "docs/operator.md",
        "docs/configs.md",
        "configs/paper/fl-fast.yaml",
        "configs/rig/s626.yaml",
        "setup.py",
        "pyproject.toml",
    ):
        assert need in names, need
    assert any(n.startswith("csrc/simboard/") and n.endswith(".c") for n in names)
    tar = tarfile.open(sdist)
    pkg_info = next(
        m for m in tar.getmembers() if m.name.count("/") == 1 and m.name.endswith("/PKG-INFO")
    )
    meta = tar.extractfile(pkg_info).read().decode()
    assert "License-Expression: MIT" in meta or "License: MIT" in meta
    assert "Classifier: Operating System :: POSIX :: Linux" in meta
    assert "Classifier: Programming Language :: C" in meta


def test_installing_the_sdist_gives_a_working_package(sdist, tmp_path):
    target = tmp_path / "site"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--target",
            str(target),
            str(sdist),
        ],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    env = {**os.environ, "PYTHONPATH": str(target)}
    code = (
        "import furuta_rt, sys; assert furuta_rt.__file__.startswith(sys.argv[1]); "
        "from furuta_rt.cli import main; "
        "main(['run', '--free-run', '--config', sys.argv[2], '--duration', '1'])"
    )
    cfg = target / "furuta_rt" / "configs" / "paper" / "fl-fast.yaml"
    assert cfg.is_file()
    proc = subprocess.run(
        [sys.executable, "-c", code, str(target), str(cfg)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "MAV{e}" in proc.stdout
