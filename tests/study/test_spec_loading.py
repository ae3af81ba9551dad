"""Sweep specs read as configs are (issue 21, items 6 and 7; issue 20's
sweep messages): the config loader's bounds, YAML 1.2 numbers, duplicate
keys and control characters refused with the line; axis counts checked
before anything is allocated; the point cap; key paths named plainly; and
a seeded fuzz that finds no traceback."""

from __future__ import annotations

import random
import subprocess
import sys
import textwrap

import pytest
from conftest import CONFIGS, ROOT

from furuta_rt import config
from furuta_rt.study import sweep as sw

BOMB = textwrap.dedent(
    """\
    a: &a ["x","x","x","x","x","x","x","x","x"]
    b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
    c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
    d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
    e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
    f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
    g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
    h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
    i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
    axes: {controller.fl.kp: *i}
    """
)


def spec_error(tmp_path, text, binary: bytes = b"") -> str:
    p = tmp_path / "spec.yaml"
    if binary:
        p.write_bytes(binary)
    else:
        p.write_text(text)
    with pytest.raises(sw.SpecError) as e:
        sw.load_spec(p)
    return str(e.value)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("seed: 010\n", "leading zero"),
        ("samples: 1:30\n", "base 60"),
        ("axes:\n  controller.fl.kp: [1.0]\naxes:\n  controller.fl.kp: [2.0]\n", "duplicate key"),
        ("set:\n  controller.fl.kp: 1.0  # \x07\n", "control character (U+0007)"),
        ("axes:\n  1: [1, 2]\n", "a dotted config key"),
        ("[" * 100000 + "]" * 100000, "nested deeper"),
        ("axes:\n  controller.fl.kp: {range: [1, .inf, 1]}\n", "finite numbers"),
        ("axes:\n  controller.fl.kp: {linspace: [1, 3, 1e9]}\n", "n at most"),
        ("axes:\n  controller.fl.kp: {range: [0, 1.0e12, 1]}\n", "at most 100000 values"),
    ],
)
def test_refused_as_the_config_loader_refuses(tmp_path, text, fragment):
    assert fragment in spec_error(tmp_path, text)


def test_an_alias_bomb_is_refused_without_expanding_it(tmp_path):
    """Refused by the loader's node count, so in a child with its address
    space capped 200 MiB above what it uses it still ends in the message."""
    p = tmp_path / "bomb.yaml"
    p.write_text(BOMB)
    code = textwrap.dedent(
        """
        import resource, sys
        from furuta_rt.study import sweep as sw
        vm = int(open("/proc/self/statm").read().split()[0]) * resource.getpagesize()
        resource.setrlimit(resource.RLIMIT_AS, (vm + 200 * 2**20, vm + 200 * 2**20))
        try:
            sw.load_spec(sys.argv[1])
        except sw.SpecError as e:
            print(e)
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, str(p)], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    assert "alias" in proc.stdout and "line" in proc.stdout


def test_yaml_1_2_numbers(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("set:\n  safety.heartbeat_timeout_s: 1e-1\nseed: 0o10\n")
    s = sw.load_spec(p)
    assert s.seed == 8 and s.set["safety.heartbeat_timeout_s"] == 0.1


def test_a_binary_file_is_a_message(tmp_path):
    assert "binary" in spec_error(tmp_path, "", binary=b"\x7fELF\x00\x01\x02")


def test_a_grid_over_the_cap_is_refused_before_building(tmp_path):
    text = "axes:\n" + "".join(
        f"  {k}: {{linspace: [1, 2, 400]}}\n" for k in ("controller.fl.kp", "controller.fl.delta1")
    )
    assert "at most 100000 points" in spec_error(tmp_path, text)


def test_an_unknown_key_under_axes_is_named_plainly(tmp_path):
    msg = spec_error(tmp_path, "axes:\n  controller.fl.kpp: [1.0, 2.0]\n")
    assert msg.startswith("axes.controller.fl.kpp in ") and "[0]" not in msg


def test_a_misspelt_section_names_the_key_not_its_contents(tmp_path):
    msg = spec_error(tmp_path, "axis:\n  controller.fl.kp: [1.0, 2.0, 3.0]\n")
    assert "got 'axis'" in msg and "did you mean 'axes'" in msg and "1.0" not in msg


# ---- fuzz ------------------------------------------------------------------------------

PIECES = [
    "set:", "axes:", "zip:", "random:", "perturb:", "samples:", "seed:", "lanes:", "axis:",
    "  controller.fl.kp:", "  plant.model.theta*:", "  controller.kind:", "  1:", "  null:",
    " [1.0, 2.0]", " {linspace: [1, 3, 5]}", " {range: [0, 1, 0.1]}", " {range: [1, .inf, 1]}",
    " {linspace: [1, 3, 1e9]}", " {uniform: [0, 1]}", " {relative: 0.1}", " &a [1, 2]", " *a",
    " *b", " 010", " 1:30", " 1e-3", " -1", " .nan", " ~", " 'x'", ' "\\x07"', " [", " {", " ]",
    " !!binary aGk=", " !!python/object:os.system", " 2026-01-01", " yes", "\x07", "\t", "- ",
    " &b [*a, *a, *a]", " [[[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]]", " {a: {b: {c: 1}}}",
]  # fmt: skip


def test_fuzzed_specs_give_a_spec_error_or_a_spec_never_a_traceback(tmp_path):
    rng = random.Random(20260221)
    base = config.load_config(CONFIGS / "paper" / "fl-fast.yaml")
    p = tmp_path / "fuzz.yaml"
    for _ in range(1500):
        lines = []
        for _ in range(rng.randint(1, 8)):
            lines.append("".join(rng.choice(PIECES) for _ in range(rng.randint(1, 3))))
        text = "\n".join(lines) + "\n"
        if rng.random() < 0.1:
            b = bytearray(text.encode())
            for _ in range(rng.randint(1, 4)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            p.write_bytes(bytes(b))
        else:
            p.write_text(text)
        try:
            spec = sw.load_spec(p)
        except sw.SpecError:
            continue
        if spec.n_points <= 50:
            sw.points(spec, base)  # points that cannot run are rows with their error


# ---- the docs' own specs (issue 20: the doc's example grid made error rows) ---------------


def _doc_specs() -> list:
    import re

    doc = (ROOT / "docs" / "sweeps.md").read_text()
    return re.findall(r"```yaml\n(.*?)```", doc, re.S)


def test_every_spec_in_the_sweep_docs_makes_only_runnable_points(tmp_path):
    from furuta_rt.config import yamlio

    base = config.load_config(CONFIGS / "paper" / "fl-fast.yaml")
    blocks = _doc_specs()
    assert len(blocks) >= 2
    for text in blocks:
        spec = sw.parse_spec(yamlio.load_yaml(text), "docs/sweeps.md")
        bad = [p.error for p in sw.points(spec, base) if p.overrides is None]
        assert not bad, bad[:3]


def test_the_first_sweep_of_the_docs_exits_0(tmp_path):
    from click.testing import CliRunner

    from furuta_rt.cli import main

    spec = tmp_path / "grid.yaml"
    spec.write_text(_doc_specs()[0])
    r = CliRunner().invoke(
        main,
        ["sweep", "--config", str(CONFIGS / "paper" / "fl-fast.yaml"), "--spec", str(spec),
         "--out", str(tmp_path / "grid"), "--workers", "1", "--quiet", "--no-plots"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "0 with errors" in r.output


def test_the_swing_up_maps_spec_loads_past_a_configs_bounds(tmp_path):
    """Issue 24's map (configs/sweeps/swingup-box.yaml, about 0.9 MB and
    58,000 values: 3,024 rigs zipped over 19 keys) is one spec: a spec has
    its own size and node bounds, a config keeps its own."""
    from furuta_rt.config import yamlio

    path = CONFIGS / "sweeps" / "swingup-box.yaml"
    assert path.stat().st_size > yamlio.MAX_BYTES
    s = sw.load_spec(path)
    assert s.n_points == 30240 and s.samples == 5  # 3,024 rigs x 2 estimates x 5 starts
    with pytest.raises(yamlio.YamlError, match="larger than"):
        yamlio.load_yaml(path.read_text())  # read as a config: refused
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * yamlio.SPEC_MAX_BYTES + "\n")
    assert "larger than" in spec_error(tmp_path, big.read_text())
