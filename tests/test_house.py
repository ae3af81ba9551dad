"""The house keeps its shape: no import cycle in the package (function-level
imports included, so none can hide), no module past its size, and one
registry entry per controller kind the C core knows."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Set

from conftest import ROOT

from furuta_rt import controllers
from furuta_rt.config import SCHEMA
from furuta_rt.core import lib

PKG = ROOT / "furuta_rt"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph() -> Dict[str, Set[str]]:
    """module -> the package modules it imports, anywhere in its body."""
    files = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph: Dict[str, Set[str]] = {}
    for name, path in files.items():
        is_pkg = path.name == "__init__.py"
        edges: Set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            targets: List[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: resolve against this module's package
                    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                    pkg = pkg[: len(pkg) - node.level + 1]
                    base = ".".join(pkg + ([base] if base else []))
                targets = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names
                ]
            edges |= {t for t in targets if t in files and t != name}
        graph[name] = edges
    return graph


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert "furuta_rt.hw.s626" in graph and graph["furuta_rt.hw.s626"]  # the graph is real
    state: Dict[str, int] = {}
    stack: List[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                cycle = stack[stack.index(m) :] + [m]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_no_module_is_too_large():
    """Python modules up to 600 lines, C files up to 800 (the house rule)."""
    big = [
        f"{p.relative_to(ROOT)}: {n}"
        for p in PKG.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 600
    ]
    big += [
        f"{p.relative_to(ROOT)}: {n}"
        for p in (ROOT / "csrc").rglob("*.[ch]")
        if (n := len(p.read_text().splitlines())) > 800
    ]
    assert not big, big


def test_every_controller_kind_of_the_c_core_is_registered_once():
    c_kinds = {getattr(lib, n) for n in dir(lib) if n.startswith("FR_CTRL_")}
    # each kind of the header registered its C operations table (controller.h)
    assert all(lib.fr_ctrl_known(k) for k in c_kinds) and not lib.fr_ctrl_known(max(c_kinds) + 1)
    assert {k.c_kind for k in controllers.REGISTRY.values()} == c_kinds
    assert len({k.c_kind for k in controllers.REGISTRY.values()}) == len(controllers.REGISTRY)
    # the schema's controller section is the registry's, key for key
    sec = SCHEMA["controller"]
    assert set(sec["kind"].choices) == set(controllers.REGISTRY)
    for k in controllers.REGISTRY.values():
        if k.keys:
            assert set(sec[k.name]) == set(k.keys)
            assert f"controller.{k.name}." in controllers.runtime_prefixes()


def _lint_imports(cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(cwd)}
    cmd = [
        sys.executable,
        "-c",
        "import sys; from importlinter.cli import lint_imports_command as c; sys.exit(c())",
    ]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_the_layer_contract_holds():
    """pyproject.toml's import-linter contract (cli -> scope -> runtime|study|envs ->
    engine -> hw -> config|params -> controllers|kalman -> core) is kept."""
    r = _lint_imports(ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "furuta_rt layers only point down KEPT" in r.stdout


def test_the_layer_contract_catches_an_upward_import(tmp_path):
    """The contract is real: a copy of the package where core imports the
    engine (even inside a function) breaks it."""
    shutil.copytree(
        PKG, tmp_path / "furuta_rt", ignore=shutil.ignore_patterns("*.so", "__pycache__")
    )
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    core = tmp_path / "furuta_rt" / "core.py"
    core.write_text(
        core.read_text() + "\n\ndef _up():\n    from furuta_rt.engine import metrics  # noqa\n"
    )
    r = _lint_imports(tmp_path)
    assert r.returncode != 0, r.stdout
    assert "BROKEN" in r.stdout and "furuta_rt.core -> furuta_rt.engine" in r.stdout
