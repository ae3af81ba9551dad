"""The house keeps its shape: no import cycle in the package (function-level
imports included, so none can hide), no module past its size, and one
registry entry per controller kind the C core knows."""

from __future__ import annotations

import ast
import os
import re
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


# ---- the configuration is read as typed attributes --------------------------------

#: a subscript of a variable holding a config (cfg[...], base_cfg[...], cfg2[...])
_CFG_SUBSCRIPT = re.compile(r"(?<![\w.])(?:cfg|\w+_cfg|cfg\d)\s*\[")
#: a dict copy or merge of one ({**cfg, ...}, dict(cfg), copy.deepcopy(...))
_CFG_COPY = re.compile(r"\{\s*\*\*\s*(?:cfg|base)\b|\bdict\(\s*(?:cfg|base)\s*\)|deepcopy\(")
_SECTIONS = "|".join(re.escape(k) for k in SCHEMA)
#: a chain of two schema keys under any name (c["loop"]["period_s"])
_KEY_CHAIN = re.compile(r"""\[\s*["'](""" + _SECTIONS + r""")["']\s*\]\s*\[\s*["'](\w+)["']\s*\]""")
#: lines that look like a config subscript but are not one: (file, text in the line)
_NOT_CONFIG = [
    # a run log's header: the config as saved in a file, read back as data
    ("furuta_rt/engine/logs.py", "run.header['config']['loop']['period_s']"),
    # the reference tools/bench_config.py measures: the deep copy replace replaced
    ("tools/bench_config.py", "copy.deepcopy(plain)"),
]


def _config_reads(files: List[Path], chains: bool) -> List[str]:
    out = []
    for p in files:
        rel = p.relative_to(ROOT).as_posix() if ROOT in p.parents else p.name
        for n, line in enumerate(p.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            hits = _CFG_SUBSCRIPT.search(code) or _CFG_COPY.search(code)
            if chains and not hits:
                m = _KEY_CHAIN.search(code)
                hits = m if m and m.group(2) in SCHEMA[m.group(1)] else None
            if hits and not any(rel == f and t in line for f, t in _NOT_CONFIG):
                out.append(f"{rel}:{n}: {line.strip()}")
    return out


def test_the_config_is_read_as_attributes_below_the_edges():
    """Outside furuta_rt/config/ a config is a frozen Config read as
    attributes (mypy checks each: a section is not subscriptable) and derived
    by config.replace (which checks again), never a dict subscripted, merged
    or deep-copied.  The grep finds what mypy cannot see (a value typed Any);
    tools/codemod_cfg_attrs.py rewrites most of what it finds."""
    pkg = [p for p in PKG.rglob("*.py") if "config" not in p.relative_to(PKG).parts[:1]]
    tools = [p for p in sorted((ROOT / "tools").glob("*.py")) if p.name != "codemod_cfg_attrs.py"]
    found = _config_reads(pkg + tools, chains=True)
    # the tests: their YAML documents (raw, doc) are data; a cfg is a Config
    tests = [p for p in sorted((ROOT / "tests").rglob("*.py")) if p.name != "test_house.py"]
    found += _config_reads(tests, chains=False)
    assert found == [], "config subscripts or copies:\n" + "\n".join(found)


def test_the_config_grep_finds_a_subscript(tmp_path):
    p = tmp_path / "x.py"
    lines = [
        'a = cfg["loop"]',
        'b = c["loop"]["period_s"]',
        'd = {**cfg, "x": 1}',
        "e = copy.deepcopy(base)",
        'f = out["verdicts"]["loop"]  # not a key path of the schema',
        "g = cfg.loop.period_s",
    ]
    p.write_text("\n".join(lines) + "\n")
    assert [x.split(": ", 1)[1] for x in _config_reads([p], True)] == lines[:4]
    assert len(_config_reads([p], False)) == 3  # the tests' chains are their documents


#: a member read through a temporary that owns C memory: params.loop_params(cfg)
#: returns an ffi.new() pointer, `.arming` a view into it that does NOT keep it
#: alive, so `.timeout_ticks` may read freed memory (it read another run's value)
_TEMP_VIEW = re.compile(
    r"\b\w+_params\([^()]*\)\.\w+\.\w+|\bffi\.new\([^()]*\)(?:\[\d+\])?\.\w+\.\w+"
)


def _temp_views(text: str) -> List[str]:
    return [m.group(0) for m in _TEMP_VIEW.finditer(text)]


def test_no_member_is_read_through_a_temporary_owner_of_c_memory():
    hits = [
        f"{p.relative_to(ROOT)}:{i}: {h}"
        for top in ("furuta_rt", "tests", "tools")
        for p in (ROOT / top).rglob("*.py")
        for i, line in enumerate(p.read_text().splitlines(), 1)
        for h in _temp_views(line)
        if p.name != "test_house.py"
    ]
    assert not hits, "bind the owner to a name first:\n" + "\n".join(hits)


def test_the_temporary_view_grep_finds_one():
    assert _temp_views("ticks = params.loop_params(cfg).arming.timeout_ticks")
    assert _temp_views('x = ffi.new("fr_loop_params *").model.beta')
    assert not _temp_views("lp = params.loop_params(cfg)\nticks = lp.arming.timeout_ticks")
