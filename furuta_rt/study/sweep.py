"""Sweep specs: what a `furuta-rt sweep` runs, as a list of points.

A spec is YAML (docs/sweeps.md has the full reference)::

    set:                        # overrides applied to every point
      plant.counts_per_rev: 1000
    axes:                       # a grid: every combination, in this order
      controller.fl.kp: [1.0, 2.0, 3.0]
      controller.fl.delta1: {linspace: [4.0, 8.0, 3]}
    zip:                        # equal-length lists varied together (one grid axis)
      plant.initial_state.q1_rad: [0.0, 0.1]
      plant.initial_state.q2_rad: [0.0, 0.02]
    samples: 200                # seeded draws, each crossed with every grid point
    seed: 1
    random:                     # any config key, drawn per sample
      plant.initial_state.q2_rad: {uniform: [-0.03, 0.03]}
    perturb:                    # the simulated rig's parameters, relative to nominal
      plant.model.theta*: {relative: 0.1}               # normal, sd 10 % (all nine)
      plant.model.beta: {relative: 0.2, dist: uniform}  # uniform within +-20 %

Every key is checked against the config schema and every listed value
coerced before anything runs; a point whose whole config is bad (say, a
grid corner with Δ2 <= κ2) becomes a row with its error.  Draws are made
here, in the parent, from ``numpy.random.default_rng([seed, sample])``:
the same seed gives the same points bit for bit, however the work is
split.
"""

from __future__ import annotations

import difflib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from furuta_rt import config as cfgmod
from furuta_rt.config import yamlio
from furuta_rt.config.types import Config
from furuta_rt.engine import checks as validate
from furuta_rt.hw import backends, plant

SPEC_KEYS = ("set", "axes", "zip", "samples", "seed", "random", "perturb", "lanes")
DISTS = ("uniform", "normal", "loguniform", "choice")
PERTURB_DISTS = ("normal", "uniform")
PLANT_MODEL_KEYS = tuple(f"theta{i}" for i in range(1, 10)) + ("beta",)
#: the most points a spec may make.  Each point is built and checked here
#: before any runs (about 0.3 ms and 1 KiB each: 100 000 points are about
#: 30 s and 100 MiB) and runs for about 10 ms of CPU (100 000 points: about
#: 8 minutes on two workers); a larger study is several sweeps.  Counted
#: from the spec's numbers before anything is allocated.
MAX_POINTS = 100_000


class SpecError(ValueError):
    """A sweep spec is not usable; ``path`` is the spec key (dotted)."""

    def __init__(self, path: str, value: Any, allowed: str, source: str = "") -> None:
        self.path, self.value, self.allowed = path, value, allowed
        where = f" in {source}" if source else ""
        super().__init__(f"{path}{where}: got {yamlio.brief(value)}; allowed: {allowed}")


@dataclass
class Point:
    """One experiment: its index, the values it varies (dotted key -> value,
    for the table), the config values it sets over the sweep's base
    (checked: the point's whole config is valid), or the error that keeps it
    from running.  The config itself is made when needed (:attr:`cfg`), so
    a large sweep holds only the overrides."""

    index: int
    inputs: Dict[str, Any]
    overrides: Optional[Dict[str, Any]] = None
    error: str = ""
    base: Optional[Config] = field(default=None, repr=False, compare=False)

    @property
    def cfg(self) -> Optional[Config]:
        if self.overrides is None or self.base is None:
            return None
        return apply(self.base, self.overrides)


@dataclass
class Spec:
    set: Dict[str, Any] = field(default_factory=dict)
    axes: List[Tuple[List[str], List[List[Any]]]] = field(default_factory=list)
    samples: int = 0
    seed: int = 0
    random: Dict[str, Dict[str, Any]] = field(default_factory=dict)
    perturb: Dict[str, Dict[str, Any]] = field(default_factory=dict)
    lanes: int = 4

    @property
    def grid_keys(self) -> List[str]:
        return [k for keys, _ in self.axes for k in keys]

    @property
    def grid_size(self) -> int:
        return math.prod(len(v) for _, v in self.axes) if self.axes else 1

    @property
    def n_points(self) -> int:
        return self.grid_size * max(self.samples, 1)


# ---- parsing ------------------------------------------------------------------


def _leaf(path: str, key: str, source: str) -> cfgmod.Field:
    """The schema Field of a dotted config key, or a SpecError naming it."""
    try:
        node = cfgmod.schema_node(key)
    except cfgmod.ConfigError as e:
        raise SpecError(f"{path}.{key}", key, e.allowed, source) from None
    if not isinstance(node, cfgmod.Field):
        raise SpecError(
            f"{path}.{key}",
            key,
            "a config value, not a section: one of "
            + ", ".join(f"{key}.{k}" for k in sorted(node)),
            source,
        )
    return node


def _coerce(path: str, key: str, value: Any, source: str) -> Any:
    f = _leaf(path, key, source)
    try:
        return f.coerce(key, value)
    except cfgmod.ConfigError as e:
        raise SpecError(path, value, e.allowed, source) from None


def _axis_values(path: str, v: Any, source: str) -> List[Any]:
    """A list, or {linspace: [a, b, n]}, {logspace: [a, b, n]} (10^a .. 10^b),
    {range: [start, stop, step]} (stop excluded, as Python's)."""
    if isinstance(v, list):
        out = v
    elif isinstance(v, dict) and len(v) == 1:
        ((kind, a),) = v.items()
        ok = (
            isinstance(a, list)
            and len(a) == 3
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in a)
        )
        if kind not in ("linspace", "logspace", "range") or not ok:
            raise SpecError(
                path,
                v,
                "a list of values, or {linspace: [a, b, n]}, "
                "{logspace: [a, b, n]}, {range: [start, stop, step]}",
                source,
            )
        if not all(math.isfinite(x) for x in a):
            raise SpecError(path, v, "finite numbers (no .inf or .nan)", source)
        if kind == "range":
            if a[2] == 0:
                raise SpecError(path, v, "a step other than 0", source)
            count = max(0, math.ceil((a[1] - a[0]) / a[2]))
            if count > MAX_POINTS:
                raise SpecError(path, v, f"at most {MAX_POINTS} values ({count} asked)", source)
            out = [float(x) for x in np.arange(a[0], a[1], a[2])]
            if all(isinstance(x, int) for x in a):
                out = [int(x) for x in out]
        else:
            if int(a[2]) != a[2] or a[2] < 1:
                raise SpecError(path, v, "n, the number of values, an integer >= 1", source)
            if a[2] > MAX_POINTS:
                raise SpecError(path, v, f"n at most {MAX_POINTS} (values of one axis)", source)
            fn = np.linspace if kind == "linspace" else np.logspace
            out = [float(x) for x in fn(a[0], a[1], int(a[2]))]
    else:
        raise SpecError(
            path,
            v,
            "a list of values, or {linspace: [a, b, n]}, "
            "{logspace: [a, b, n]}, {range: [start, stop, step]}",
            source,
        )
    if not out:
        raise SpecError(path, v, "at least one value (an empty axis makes no points)", source)
    return out


def _mapping(raw: Dict[str, Any], key: str, source: str) -> Dict[str, Any]:
    v = raw.get(key)
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise SpecError(key, v, "a mapping of config keys (dotted) to values", source)
    for k in v:
        if not isinstance(k, str):
            raise SpecError(
                f"{key}.{k}", k, "a dotted config key (text), e.g. controller.fl.kp", source
            )
    return v


def _expand_plant_model(path: str, key: str, source: str) -> List[str]:
    if key == "plant.model.theta*":
        return [f"plant.model.theta{i}" for i in range(1, 10)]
    if key == "plant.model.*":
        return [f"plant.model.{k}" for k in PLANT_MODEL_KEYS]
    if not key.startswith("plant.model.") or key.split(".", 2)[2] not in PLANT_MODEL_KEYS:
        _leaf(path, key, source)  # an unknown key says so, with a suggestion
        raise SpecError(
            f"{path}.{key}",
            key,
            "a key of the simulated rig's model: "
            "plant.model.theta1 .. theta9, plant.model.beta, or "
            "plant.model.theta* (all nine)",
            source,
        )
    return [key]


def parse_spec(raw: Any, source: str = "") -> Spec:
    """Check a spec mapping; every error names the spec key."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise SpecError("(top level)", raw, "a mapping with keys " + ", ".join(SPEC_KEYS), source)
    for k in raw:
        if k not in SPEC_KEYS:
            close = difflib.get_close_matches(str(k), SPEC_KEYS, n=1)
            raise SpecError(
                str(k),
                k,
                "a spec key: "
                + ", ".join(SPEC_KEYS)
                + (f" (did you mean {close[0]!r}?)" if close else ""),
                source,
            )
    spec = Spec()
    for k, v in _mapping(raw, "set", source).items():
        _leaf("set", k, source)
        spec.set[k] = _coerce(f"set.{k}", k, v, source)
    seen: Dict[str, str] = {k: "set" for k in spec.set}

    def claim(section: str, k: str) -> None:
        if k in seen:
            raise SpecError(f"{section}.{k}", k, f"a key not already varied by {seen[k]}", source)
        seen[k] = section

    for k, v in _mapping(raw, "axes", source).items():
        _leaf("axes", k, source)  # an unknown key named as axes.KEY
        claim("axes", k)
        vals = [
            _coerce(f"axes.{k}[{i}]", k, x, source)
            for i, x in enumerate(_axis_values(f"axes.{k}", v, source))
        ]
        spec.axes.append(([k], [[x] for x in vals]))
    zipped = _mapping(raw, "zip", source)
    if zipped:
        cols, n = [], None
        for k, v in zipped.items():
            _leaf("zip", k, source)
            claim("zip", k)
            vals = [
                _coerce(f"zip.{k}[{i}]", k, x, source)
                for i, x in enumerate(_axis_values(f"zip.{k}", v, source))
            ]
            if n is not None and len(vals) != n:
                raise SpecError(f"zip.{k}", v, f"{n} values, as many as the other zip keys", source)
            n = len(vals)
            cols.append(vals)
        spec.axes.append((list(zipped), [list(r) for r in zip(*cols)]))

    for k, d in _mapping(raw, "random", source).items():
        claim("random", k)
        spec.random[k] = _parse_dist(f"random.{k}", k, d, source)
    for k, d in _mapping(raw, "perturb", source).items():
        for key in _expand_plant_model("perturb", k, source):
            claim("perturb", key)
            spec.perturb[key] = _parse_perturb(f"perturb.{k}", d, source)

    samples = raw.get("samples", 0)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise SpecError("samples", samples, "an integer >= 0", source)
    if (spec.random or spec.perturb) and samples < 1:
        raise SpecError(
            "samples",
            raw.get("samples"),
            "an integer >= 1: how many draws of random and perturb",
            source,
        )
    if samples and not (spec.random or spec.perturb):
        raise SpecError("samples", samples, "0 without random or perturb (nothing to draw)", source)
    spec.samples = samples
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError("seed", seed, "an integer >= 0", source)
    spec.seed = seed
    lanes = raw.get("lanes", 4)
    if isinstance(lanes, bool) or not isinstance(lanes, int) or not 1 <= lanes <= 8:
        raise SpecError(
            "lanes",
            lanes,
            "an integer 1..8: experiments run side by side in one "
            "C call (the numbers do not depend on it)",
            source,
        )
    spec.lanes = lanes
    if spec.n_points > MAX_POINTS:
        raise SpecError("axes", spec.n_points, f"at most {MAX_POINTS} points", source)
    return spec


def _parse_dist(path: str, key: str, d: Any, source: str) -> Dict[str, Any]:
    f = _leaf("random", key, source)
    allowed = (
        "{uniform: [lo, hi]}, {normal: [mean, sd]}, {loguniform: [lo, hi]} or {choice: [values...]}"
    )
    if not isinstance(d, dict) or len(d) != 1:
        raise SpecError(path, d, allowed, source)
    ((kind, a),) = d.items()
    if kind not in DISTS or not isinstance(a, list):
        raise SpecError(path, d, allowed, source)
    if kind == "choice":
        if not a:
            raise SpecError(path, d, "at least one value to choose from", source)
        return {"choice": [_coerce(f"{path}.choice[{i}]", key, x, source) for i, x in enumerate(a)]}
    if f.kind not in ("float", "int"):
        raise SpecError(path, d, f"{{choice: [...]}} for a {f.kind} key", source)
    if len(a) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in a):
        raise SpecError(path, d, allowed, source)
    lo, hi = float(a[0]), float(a[1])
    if kind in ("uniform", "loguniform") and not lo < hi:
        raise SpecError(path, d, "lo < hi", source)
    if kind == "loguniform" and lo <= 0:
        raise SpecError(path, d, "0 < lo < hi", source)
    if kind == "normal" and not hi > 0:
        raise SpecError(path, d, "a standard deviation > 0", source)
    if kind == "normal" and f.kind == "int":
        raise SpecError(path, d, "uniform or choice for an integer key", source)
    if kind in ("uniform", "loguniform"):  # both ends must be allowed values
        _coerce(f"{path}[0]", key, int(lo) if f.kind == "int" else lo, source)
        _coerce(f"{path}[1]", key, int(hi) if f.kind == "int" else hi, source)
    return {kind: [lo, hi], "int": f.kind == "int"}


def _parse_perturb(path: str, d: Any, source: str) -> Dict[str, Any]:
    allowed = "{relative: r} (normal, sd r of the nominal) or {relative: r, dist: uniform}"
    if not isinstance(d, dict) or set(d) - {"relative", "dist"} or "relative" not in d:
        raise SpecError(path, d, allowed, source)
    r, dist = d["relative"], d.get("dist", "normal")
    if isinstance(r, bool) or not isinstance(r, (int, float)) or not r > 0:
        raise SpecError(f"{path}.relative", r, "a number > 0 (0.1 = 10 %)", source)
    if dist not in PERTURB_DISTS:
        raise SpecError(f"{path}.dist", dist, "normal or uniform", source)
    if dist == "uniform" and r >= 1:
        raise SpecError(
            f"{path}.relative",
            r,
            "< 1 for a uniform perturbation: at 1 or more the parameter can reach 0 or below",
            source,
        )
    return {"relative": float(r), "dist": dist}


def load_spec(path: Union[str, Path]) -> Spec:
    """Read a spec as configs are read (furuta_rt/config/yamlio.py): bounded
    (size, nesting, aliases, expanded nodes), YAML 1.2 numbers, no duplicate
    keys, no control characters; every refusal a SpecError naming the line."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            data = f.read(yamlio.SPEC_MAX_BYTES + 1)
    except OSError as e:
        raise SpecError("--spec", str(p), f"a readable YAML file ({e.strerror})") from None
    try:
        text = yamlio.decode(data, yamlio.SPEC_MAX_BYTES)
        raw = yamlio.load_yaml(text, yamlio.SPEC_MAX_BYTES, yamlio.SPEC_MAX_NODES)
    except yamlio.YamlError as e:
        raise SpecError("--spec", str(p), f"a sweep spec read as configs are: {e}") from None
    return parse_spec(raw, str(p))


# ---- points ---------------------------------------------------------------------


def _draw(rng: np.random.Generator, d: Dict[str, Any]) -> Any:
    if "choice" in d:
        return d["choice"][int(rng.integers(len(d["choice"])))]
    if "uniform" in d:
        lo, hi = d["uniform"]
        if d["int"]:
            return int(rng.integers(int(math.ceil(lo)), int(math.floor(hi)) + 1))
        return float(rng.uniform(lo, hi))
    if "loguniform" in d:
        lo, hi = d["loguniform"]
        v = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        return int(round(v)) if d["int"] else v
    mean, sd = d["normal"]
    return float(rng.normal(mean, sd))


def _perturbed(rng: np.random.Generator, nominal: float, p: Dict[str, Any]) -> float:
    z = rng.normal() if p["dist"] == "normal" else rng.uniform(-1.0, 1.0)
    return float(nominal * (1.0 + p["relative"] * z))


def sample_values(spec: Spec, sample: int, base: Config) -> Tuple[Dict[str, Any], Dict[str, float]]:
    """The draws of one sample: random values, and the perturbation factors
    (1 + r z) of each perturbed plant.model key.  From
    default_rng([seed, sample]) alone: the same for every grid point and
    however the sweep is split."""
    rng = np.random.default_rng([spec.seed, sample])
    rand = {k: _draw(rng, d) for k, d in spec.random.items()}
    factors = {k: _perturbed(rng, 1.0, p) for k, p in spec.perturb.items()}
    return rand, factors


def apply(base: Config, overrides: Mapping[str, Any]) -> Config:
    """base with the dotted-key values set (config.replace: checked again)."""
    return cfgmod.replace(base, overrides, "the sweep")


def sweep_base(spec: Spec, base: Config) -> Config:
    """The base config with the spec's ``set`` applied: what every point's
    overrides go over."""
    return apply(base, spec.set)


def points(spec: Spec, base: Config) -> List[Point]:
    """Every point of the spec over a validated base config, in order: the
    grid (first axis slowest), and within each grid point the samples."""
    base = sweep_base(spec, base)
    grid = list(itertools.product(*[vals for _, vals in spec.axes])) if spec.axes else [()]
    draws = [sample_values(spec, s, base) for s in range(spec.samples)] or [({}, {})]
    out: List[Point] = []
    for combo in grid:
        gvals: Dict[str, Any] = {}
        for (keys, _), row in zip(spec.axes, combo):
            gvals.update(zip(keys, row))
        for s, (rand, factors) in enumerate(draws):
            inputs: Dict[str, Any] = dict(gvals)
            if spec.samples:
                inputs["sample"] = s
            inputs.update(rand)
            out.append(_make_point(len(out), base, inputs, factors))
    return out


def _make_point(
    index: int, base: Config, inputs: Dict[str, Any], factors: Dict[str, float]
) -> Point:
    # config.replace: the sections a point sets are new, the rest shared with base
    overrides: Dict[str, Any] = {}
    try:
        for k, v in inputs.items():
            if k != "sample":
                overrides[k] = _leaf("", k, "").coerce(k, v)
        cfg = cfgmod.replace(base, overrides, "")
        if factors:
            th, beta = plant.plant_theta(cfg)
            nominal = dict(zip(PLANT_MODEL_KEYS, list(th) + [beta]))
            drawn: Dict[str, Any] = {}
            for k, f in factors.items():
                name = k.split(".", 2)[2]
                v = nominal[name] * f
                inputs[k] = v
                drawn[k] = overrides[k] = cfgmod.schema_node(k).coerce(k, v)
            cfg = cfgmod.replace(cfg, drawn, "")
    except cfgmod.ConfigError as e:
        return Point(index, inputs, None, f"config error: {e}")
    errs = [f for f in validate.findings(cfg) if f.level == "error"]
    if errs:
        return Point(index, inputs, None, "; ".join(f"config error: {f.as_error()}" for f in errs))
    return Point(index, inputs, overrides, base=base)


def check_base(cfg: Config, source: str = "") -> None:
    """A sweep runs on the C plant (batch.c): the backend must be one the
    batch reproduces (backend.kind sim)."""
    if not backends.of(cfg).batchable:
        ok = [k.name for k in backends.registry().values() if k.batchable]
        raise SpecError(
            "backend.kind",
            cfg.backend.kind,
            f"{', '.join(ok)}: a sweep runs every point on the simulated plant in free-run",
            source,
        )


def input_columns(spec: Spec) -> List[str]:
    cols = list(spec.grid_keys)
    if spec.samples:
        cols.append("sample")
    cols += list(spec.random) + list(spec.perturb)
    return cols


def describe(spec: Spec) -> str:
    parts = []
    if spec.axes:
        parts.append(" x ".join(f"{'+'.join(keys)} ({len(vals)})" for keys, vals in spec.axes))
    if spec.samples:
        parts.append(f"{spec.samples} samples (seed {spec.seed})")
    return f"{spec.n_points} points: " + (" x ".join(parts) if parts else "one point")


def summary_keys() -> Sequence[str]:
    """The index names, as `run --summary-json` writes them (fits flattened)."""
    return (
        "mav_e",
        "rms_e",
        "rms_tau",
        "iae",
        "ise",
        "iae_fit.m",
        "iae_fit.b",
        "ise_fit.m",
        "ise_fit.b",
    )
