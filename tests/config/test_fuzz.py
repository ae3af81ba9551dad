"""A seeded fuzz of configs: mutated copies of the shipped configs through
`check` (in process: furuta_rt.engine.checks.check_text), a runtime `set`
(furuta_rt.runtime.changes.prepare), a free-run of those that pass (short
by construction), and a sample through the CLI in subprocesses.  Each ends
in a config error naming a key (or a document error with its line), or in
a config whose every value is inside its documented range; never a
traceback, never a hang."""

from __future__ import annotations

import math
import random
import subprocess
import sys
from typing import Any, Dict, List, Tuple

import pytest
from conftest import CONFIGS, ROOT

from furuta_rt import config
from furuta_rt.config.schema import SCHEMA, Field
from furuta_rt.engine import checks, experiment
from furuta_rt.runtime import changes
from furuta_rt.runtime.errors import SupervisorError

SEED = 20161
N_MUTATIONS = 600
N_CLI = 20
BASES = sorted(CONFIGS.glob("paper/*.yaml")) + [CONFIGS / "rig" / "s626-simulated.yaml"]


def leaves(schema: Dict[str, Any] = SCHEMA, path: str = "") -> List[Tuple[str, Field]]:
    out: List[Tuple[str, Field]] = []
    for k, node in schema.items():
        sub = f"{path}.{k}" if path else k
        out.extend(leaves(node, sub) if isinstance(node, dict) else [(sub, node)])
    return out


LEAVES = leaves()
ODD = [
    "1e300",
    "-1e300",
    "1.0e+300",
    ".inf",
    "-.inf",
    ".nan",
    "1:30",
    "010",
    "0o17",
    "0x1f",
    "yes",
    "on",
    "~",
    "''",
    "abc",
    "[]",
    "[1, 2]",
    "[1, 2, 3, 4]",
    "{a: 1}",
    "1e-3",
    "1e3",
    "-1",
    "0",
    "1",
    "4294967296",
    "99999999999999999999",
    "true",
    "&x [1, *x]",
    "!!binary AA",
    "[" * 40 + "]" * 40,
    "'" + "x" * 5000 + "'",
]


def value_for(rng: random.Random, f: Field) -> str:
    r = rng.random()
    if r < 0.45:
        return rng.choice(ODD)
    if f.kind in ("float", "int", "floats", "ints"):
        lo = f.ge if f.ge is not None else (f.gt if f.gt is not None else -1e3)
        hi = f.le if f.le is not None else (f.lt if f.lt is not None else 1e3)
        pick = rng.choice([lo, hi, lo + (hi - lo) * rng.random(), hi * 1.5 + 1, lo - 1])
        v = repr(int(pick)) if f.kind in ("int", "ints") else repr(float(pick))
        if f.kind in ("floats", "ints"):
            n = f.length or 2
            return "[" + ", ".join([v] * (n if rng.random() < 0.8 else n + 1)) + "]"
        return v
    if f.choices:
        return rng.choice(list(f.choices) + ["nope"])
    if f.kind == "bool":
        return rng.choice(["true", "false", "1", "no"])
    return rng.choice(["a/b", "/dev/null", "1", "[x]"])


def mutate(rng: random.Random, text: str) -> Tuple[str, List[str]]:
    """A mutated document and --set assignments."""
    lines = text.splitlines()
    sets: List[str] = []
    kind = rng.random()
    if kind < 0.55:  # one to three values through --set
        for _ in range(rng.randint(1, 3)):
            path, f = rng.choice(LEAVES)
            sets.append(f"{path}={value_for(rng, f)}")
    elif kind < 0.75:  # a value appended as a (possibly duplicate) section
        path, f = rng.choice(LEAVES)
        parts = path.split(".")
        doc = value_for(rng, f)
        for p in reversed(parts):
            doc = "{" + f"{p}: {doc}" + "}"
        lines.append(parts[0] + ": " + doc.split(": ", 1)[1][:-1] if rng.random() < 0.5 else doc)
    elif kind < 0.85:  # a line dropped, doubled, or a key misspelt
        i = rng.randrange(len(lines))
        op = rng.choice(["drop", "double", "typo"])
        if op == "drop":
            del lines[i]
        elif op == "double":
            lines.insert(i, lines[i])
        else:
            lines[i] = lines[i].replace(":", "x:", 1)
    elif kind < 0.92:  # bytes: garbage, indentation broken
        i = rng.randrange(len(lines))
        lines[i] = rng.choice(["\t" + lines[i], lines[i] + " ]", "{{", "- x", "a: b: c"])
    else:  # a short run: the ones that pass are run below
        d = rng.choice([0.5, 1.0, 2.0])
        sets += [f"experiment.duration_s={d}", f"experiment.window_s=[0, {d}]"]
        path, f = rng.choice(LEAVES)
        if not path.startswith(("experiment.", "loop.pacing", "backend.")):
            sets.append(f"{path}={value_for(rng, f)}")
    return "\n".join(lines) + "\n", sets


def in_range(path: str, f: Field, v: Any) -> bool:
    vals = v if isinstance(v, list) else [v]
    for x in vals:
        if x is None:
            if not f.nullable:
                return False
            continue
        if isinstance(x, float) and not math.isfinite(x):
            return False
        if isinstance(x, (int, float)) and not isinstance(x, bool):
            if f.gt is not None and not x > f.gt or f.ge is not None and not x >= f.ge:
                return False
            if f.lt is not None and not x < f.lt or f.le is not None and not x <= f.le:
                return False
        if f.choices and x not in f.choices:
            return False
    return True


def assert_names_a_key(e: config.ConfigError) -> None:
    msg = str(e)
    assert len(msg) < 2000, msg[:200]
    if isinstance(e, config.DocumentError):
        assert "line " in msg or "file" in msg or "document" in msg, msg
    else:
        assert e.path and msg.startswith(e.path), msg


def cases() -> List[Tuple[str, str, List[str], List[str]]]:
    """(base config, mutated text, --set, the assignments of a runtime set:
    the --set, or for a mutated document one drawn like them)."""
    rng = random.Random(SEED)
    texts = {str(p): p.read_text() for p in BASES}
    out = []
    for _ in range(N_MUTATIONS):
        base = rng.choice(list(texts))
        text, sets = mutate(rng, texts[base])
        runtime = sets or [f"{path}={value_for(rng, f)}" for path, f in [rng.choice(LEAVES)]]
        out.append((base, text, sets, runtime))
    return out


CASES = cases()


def test_mutated_configs_through_check_set_and_free_run():
    outcomes = {"error": 0, "ok": 0, "ran": 0, "set_ok": 0, "set_refused": 0}
    live = {str(p): config.load_config(p) for p in BASES}
    for base, text, sets, runtime in CASES:
        cfg, errors, found = checks.check_text(text, sets, base)
        if cfg is not None and not errors:  # what `check` prints beside the findings
            assert "verdicts" in checks.tuning_for_check(cfg, found)
        errs = list(errors) + [f.as_error(base) for f in found if f.level == "error"]
        for e in errs:
            assert_names_a_key(e)
        if errs:
            outcomes["error"] += 1
        else:
            outcomes["ok"] += 1
            assert cfg is not None
            for path, f in LEAVES:
                assert in_range(path, f, config.get_path(cfg, path)), (
                    path,
                    config.get_path(cfg, path),
                )
            if cfg.experiment.duration_s <= 2 and experiment.backends.virtual_time_ok(cfg):
                res = experiment.free_run(cfg)
                assert res.state in experiment.END_STATES
                outcomes["ran"] += 1
        # a runtime `set` on the base config, as the daemon checks it
        try:
            new, _, _ = changes.prepare(live[base], runtime, engaged=True)
        except (config.ConfigError, checks.ConfigErrors, SupervisorError) as e:
            for x in getattr(e, "errors", [e]):
                if isinstance(x, config.ConfigError):
                    assert_names_a_key(x)
            outcomes["set_refused"] += 1
        else:
            outcomes["set_ok"] += 1
            for path, f in LEAVES:
                assert in_range(path, f, config.get_path(new, path))
    print(outcomes)
    assert sum(outcomes[k] for k in ("error", "ok")) == N_MUTATIONS >= 500
    assert outcomes["error"] > 100 and outcomes["ok"] > 20 and outcomes["ran"] >= 5
    assert outcomes["set_refused"] + outcomes["set_ok"] == N_MUTATIONS
    assert outcomes["set_refused"] > 100 and outcomes["set_ok"] > 10


@pytest.mark.parametrize("i", range(0, N_MUTATIONS, N_MUTATIONS // N_CLI))
def test_a_sample_through_the_cli(tmp_path, i):
    base, text, sets, _ = CASES[i]
    p = tmp_path / "c.yaml"
    p.write_text(text)
    args = [a for s in sets for a in ("--set", s)]
    for cmd, allowed in ((["check"], (0, 2)), (["run", "--free-run"], (0, 2, 3))):
        proc = subprocess.run(
            [sys.executable, "-m", "furuta_rt", *cmd, "--config", str(p), *args],
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=60,
        )
        out = proc.stdout + proc.stderr
        assert "Traceback" not in out, out[-3000:]
        assert proc.returncode in allowed, (cmd, sets, out[-2000:])
        if proc.returncode == 2 and cmd == ["check"]:
            assert "error:" in out
        if proc.returncode == 0 and cmd == ["check"]:
            cfg = config.load_config(p, sets)
            if cfg.experiment.duration_s > 2:
                break  # only short runs are free-run here
