"""The import refuses a stale C core: the build embeds a hash of csrc/
(furuta_rt/_build.py, furuta_rt/_srchash.py), and an editable install whose
csrc/ was edited since says which command rebuilds, instead of testing the
old C.  On a copy of the package, its sources and its built module."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest
from conftest import ROOT

from furuta_rt import _srchash
from furuta_rt.core import ffi, lib


def test_the_build_embeds_the_hash_of_the_tree_it_was_built_from():
    built = ffi.string(lib.fr_build_source_hash()).decode()
    assert built == _srchash.source_hash(ROOT / "csrc")  # this tree is fresh: tests run


def _import_core(where):
    return subprocess.run(
        [sys.executable, "-c", "import furuta_rt.core, sys; print(furuta_rt.core.__file__)"],
        cwd=where,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_an_edited_csrc_beside_the_package_refuses_the_import(tmp_path):
    shutil.copytree(
        ROOT / "furuta_rt", tmp_path / "furuta_rt", ignore=shutil.ignore_patterns("__pycache__")
    )
    shutil.copytree(ROOT / "csrc", tmp_path / "csrc")
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    fresh = _import_core(tmp_path)
    assert fresh.returncode == 0, fresh.stderr
    assert fresh.stdout.strip() == str(tmp_path / "furuta_rt" / "core.py")  # the copy's
    with open(tmp_path / "csrc" / "loop.c", "a") as f:
        f.write("/* an edit after the build */\n")
    stale = _import_core(tmp_path)
    assert stale.returncode != 0
    assert "StaleBuildError" in stale.stderr and "built from other sources" in stale.stderr
    assert f"`{_srchash.REBUILD}`" in stale.stderr and str(tmp_path / "csrc") in stale.stderr
    # an installed package has no source tree beside it: nothing to compare
    shutil.rmtree(tmp_path / "csrc")
    assert _import_core(tmp_path).returncode == 0


def test_a_core_built_before_the_check_is_stale_too(tmp_path):
    """A module without the embedded hash (built by an older _build.py)."""
    (tmp_path / "csrc").mkdir()
    (tmp_path / "csrc" / "furuta.h").write_text("/* */\n")
    (tmp_path / "pyproject.toml").write_text("")

    class OldLib:
        pass

    with pytest.raises(ImportError, match="rebuild it with `pip install -e .`"):
        _srchash.check_fresh(ffi, OldLib(), tmp_path / "furuta_rt")


def test_the_command_line_reports_a_stale_core_in_one_line(tmp_path):
    """`furuta-rt` (and `python -m furuta_rt`) on a stale core: the error and
    the command that rebuilds, exit status 2, no traceback."""
    shutil.copytree(
        ROOT / "furuta_rt", tmp_path / "furuta_rt", ignore=shutil.ignore_patterns("__pycache__")
    )
    shutil.copytree(ROOT / "csrc", tmp_path / "csrc")
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    with open(tmp_path / "csrc" / "loop.c", "a") as f:
        f.write("/* an edit after the build */\n")
    r = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "status"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith("error: furuta_rt: the C core") and _srchash.REBUILD in r.stderr
