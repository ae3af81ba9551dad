"""The cost of deriving configs (config.replace) beside what it replaced.

    .venv/bin/python tools/bench_config.py [--spec configs/sweeps/swingup-box.yaml]

Prints, measured in the same run: config.replace of a sweep point's keys
per point; the deep copy of the config as a dict plus setting the same keys
(what the sweep and the tuner did before the typed config); the cross-field
findings every point is checked with (engine/checks.findings); and
sweep.points over the whole spec (the swing-up map: every point built and
checked) per point.  Figures only; no assertion on speed.
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path
from typing import Any, Callable, Dict

import yaml

from furuta_rt import config
from furuta_rt.engine import checks
from furuta_rt.study import sweep as sw

ROOT = Path(__file__).resolve().parents[1]


def best_us(fn: Callable[[], Any], n: int, rounds: int = 3) -> float:
    out = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        out.append((time.perf_counter() - t0) / n * 1e6)
    return min(out)


def _dict_set(d: Dict[str, Any], dotted: str, value: Any) -> None:
    *path, last = dotted.split(".")
    for p in path:
        d = d[p]
    d[last] = value


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "configs" / "sweeps" / "swingup-box.yaml"))
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper" / "fl-fast.yaml"))
    a = ap.parse_args()
    # (the map's spec is past a config's 256 KiB bound: read it as plain YAML)
    spec = sw.parse_spec(yaml.safe_load(Path(a.spec).read_text()), a.spec)
    base = sw.sweep_base(spec, config.load_config(a.config))
    pts = sw.points(spec, base)[:1]
    point = dict(pts[0].overrides or {})
    n = 2000
    rep = best_us(lambda: config.replace(base, point, "the sweep"), n)
    plain = base.to_dict()

    def deep() -> None:
        d = copy.deepcopy(plain)
        for k, v in point.items():
            _dict_set(d, k, v)

    ref = best_us(deep, n)
    fnd = best_us(lambda: checks.findings(base), 200)
    print(f"a point of {Path(a.spec).name}: {len(point)} keys ({', '.join(point)})")
    print(f"  config.replace           {rep:9.1f} us/point")
    print(f"  deepcopy + set (before)  {ref:9.1f} us/point   (reference)")
    print(f"  checks.findings          {fnd:9.1f} us/point   (every point, before and after)")
    t0 = time.perf_counter()
    allp = sw.points(spec, config.load_config(a.config))
    wall = time.perf_counter() - t0
    print(
        f"  sweep.points: {len(allp)} points in {wall:.2f} s = {wall / len(allp) * 1e6:.0f} us/point"
    )


if __name__ == "__main__":
    main()
