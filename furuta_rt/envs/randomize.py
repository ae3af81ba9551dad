"""Domain randomisation: each episode's plant drawn from ranges.

``randomize=`` takes a mapping (every key optional; None or False: none):

``theta``
    ``{"identify": PATH, "sigmas": 1.0}``: theta1..theta9 of the plant drawn
    from N(theta, (sigmas * theta_std)^2) of an ``identify`` result JSON
    (its ``theta`` and ``theta_std``), redrawn until within the schema's
    bounds of ``plant.model.thetaN``; or ``{"box": {"theta5": [lo, hi],
    ...}}``: those drawn uniformly, the others as configured.
``friction``
    ``[lo, hi]``: theta6..theta9 (viscous and Coulomb friction) scaled by
    one factor drawn uniformly (after ``theta``).
``counts_per_rev``
    a list of encoder resolutions to choose from (counts per revolution).
``delay_ticks``
    ``[lo, hi]``: the action delay, whole ticks, uniform.
``torque_gain`` / ``torque_offset_nm``
    ``[lo, hi]``: the amplifier's gain and bias (the plant gets
    gain * tau + offset).
``initial_state``
    ``{"q1_rad": [lo, hi], "q2_rad": ..., "dq1_rad_s": ..., "dq2_rad_s": ...}``:
    replaces the task's own start range for those coordinates.

Every range is checked when the environment is made: a range outside its
parameter's bounds is a ConfigError naming ``randomize.<key>``.  Draws come
from the environment's ``np_random`` (seeded by ``reset(seed=...)``); what
was drawn is ``info["plant"]`` of each reset.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from furuta_rt.config import ConfigError, schema_node
from furuta_rt.config.types import Config
from furuta_rt.core import lib

from .config import Plant

Range = Tuple[float, float]
KEYS = (
    "theta",
    "friction",
    "counts_per_rev",
    "delay_ticks",
    "torque_gain",
    "torque_offset_nm",
    "initial_state",
)
STATE_KEYS = ("q1_rad", "q2_rad", "dq1_rad_s", "dq2_rad_s")


def _range(path: str, value: Any, lo: float, hi: float, what: str) -> Range:
    """[a, b] with lo <= a <= b <= hi (lo/hi: the parameter's bounds)."""
    ok = (
        isinstance(value, (list, tuple))
        and len(value) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        and all(math.isfinite(float(v)) for v in value)
    )
    if ok and lo <= float(value[0]) <= float(value[1]) <= hi:
        return float(value[0]), float(value[1])
    raise ConfigError(path, value, f"[lo, hi] with {lo:g} <= lo <= hi <= {hi:g} ({what})")


def _field_range(path: str, value: Any, key: str) -> Range:
    """A range within the schema bounds of config key ``key``."""
    f = schema_node(key)
    lo = f.gt if f.gt is not None else (f.ge if f.ge is not None else -math.inf)
    hi = f.lt if f.lt is not None else (f.le if f.le is not None else math.inf)
    r = _range(path, value, lo, hi, f"the bounds of {key}")
    for v in r:  # gt/lt are strict
        f.coerce(path, v)
    return r


class Randomizer:
    """The checked ranges of one ``randomize=`` mapping over a config."""

    def __init__(self, spec: Any, cfg: Config) -> None:
        self.cfg = cfg
        if spec is None or spec is False:
            spec = {}
        if not isinstance(spec, Mapping):
            raise ConfigError(
                "randomize", spec, "a mapping with keys " + ", ".join(KEYS) + " (or None)"
            )
        for k in spec:
            if k not in KEYS:
                raise ConfigError(f"randomize.{k}", spec[k], "a known key: " + ", ".join(KEYS))
        self.active = bool(spec)
        self.theta_mean: Optional[np.ndarray] = None
        self.theta_std: Optional[np.ndarray] = None
        self.theta_box: Dict[int, Range] = {}
        self._theta(spec.get("theta"))
        tau = float(cfg.safety.tau_max_nm)
        f = spec.get("friction")
        self.friction = (
            None if f is None else _range("randomize.friction", f, 0.0, 10.0, "a factor")
        )
        self.counts = self._counts(spec.get("counts_per_rev"))
        d = spec.get("delay_ticks")
        self.delay = None if d is None else self._delay(d)
        g = spec.get("torque_gain")
        self.gain = None if g is None else _range("randomize.torque_gain", g, 0.0, 10.0, "a gain")
        o = spec.get("torque_offset_nm")
        self.offset = (
            None
            if o is None
            else _range("randomize.torque_offset_nm", o, -tau, tau, "within safety.tau_max_nm, N·m")
        )
        self.state: Dict[int, Range] = {}
        s = spec.get("initial_state")
        if s is not None:
            if not isinstance(s, Mapping):
                raise ConfigError(
                    "randomize.initial_state", s, "a mapping of " + ", ".join(STATE_KEYS)
                )
            for k, v in s.items():
                if k not in STATE_KEYS:
                    raise ConfigError(
                        f"randomize.initial_state.{k}", v, "one of " + ", ".join(STATE_KEYS)
                    )
                self.state[STATE_KEYS.index(k)] = _field_range(
                    f"randomize.initial_state.{k}", v, f"plant.initial_state.{k}"
                )

    def _theta(self, t: Any) -> None:
        if t is None:
            return
        if (
            not isinstance(t, Mapping)
            or not (set(t) <= {"identify", "sigmas", "box"})
            or (("identify" in t) == ("box" in t))
        ):
            raise ConfigError(
                "randomize.theta",
                t,
                "{'identify': PATH, 'sigmas': k} or {'box': {'thetaN': [lo, hi]}}",
            )
        if "box" in t:
            box = t["box"]
            if not isinstance(box, Mapping):
                raise ConfigError("randomize.theta.box", box, "a mapping thetaN: [lo, hi]")
            for k, v in box.items():
                names = [f"theta{i}" for i in range(1, 10)] + ["beta"]
                if k not in names:
                    raise ConfigError(f"randomize.theta.box.{k}", v, "theta1..theta9 or beta")
                self.theta_box[names.index(k)] = _field_range(
                    f"randomize.theta.box.{k}", v, f"plant.model.{k}"
                )
            return
        path = t["identify"]
        try:
            doc = json.loads(Path(path).read_text())
            mean = np.asarray(doc["theta"], dtype=float)
            std = np.asarray(doc["theta_std"], dtype=float)
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ConfigError(
                "randomize.theta.identify",
                path,
                f"an identify result JSON with theta and theta_std ({e})",
            ) from None
        if (
            mean.shape != (9,)
            or std.shape != (9,)
            or not (np.isfinite(std).all() and (std >= 0).all())
        ):
            raise ConfigError(
                "randomize.theta.identify",
                path,
                "theta and theta_std of 9 finite numbers, theta_std >= 0",
            )
        for i, v in enumerate(mean):
            schema_node(f"plant.model.theta{i + 1}").coerce(
                f"randomize.theta.identify: theta{i + 1}", float(v)
            )
        k = t.get("sigmas", 1.0)
        self.sigmas = _range("randomize.theta.sigmas", [k, k], 0.0, 10.0, "standard errors")[0]
        self.theta_mean, self.theta_std = mean, std

    def _counts(self, c: Any) -> Optional[List[int]]:
        if c is None:
            return None
        f = schema_node("plant.counts_per_rev")
        if not isinstance(c, (list, tuple)) or not c:
            raise ConfigError(
                "randomize.counts_per_rev", c, "a list of counts per revolution to choose from"
            )
        return [int(f.coerce("randomize.counts_per_rev", v)) for v in c]

    @staticmethod
    def _delay(d: Any) -> Tuple[int, int]:
        r = _range("randomize.delay_ticks", d, 0, lib.FR_VENV_MAX_DELAY, "whole ticks")
        if r[0] != int(r[0]) or r[1] != int(r[1]):
            raise ConfigError("randomize.delay_ticks", d, "[lo, hi] whole ticks")
        return int(r[0]), int(r[1])

    def _draw_theta(
        self, rng: np.random.Generator, theta: List[float], beta: float
    ) -> Tuple[List[float], float]:
        if self.theta_mean is not None and self.theta_std is not None:
            fields = [schema_node(f"plant.model.theta{i + 1}") for i in range(9)]
            for i in range(9):
                for _ in range(1000):  # truncated to the bounds by redrawing
                    v = float(rng.normal(self.theta_mean[i], self.sigmas * self.theta_std[i]))
                    if v > fields[i].gt and v <= fields[i].le:
                        break
                else:
                    v = float(self.theta_mean[i])
                theta[i] = v
        for i, (lo, hi) in sorted(self.theta_box.items()):
            v = float(rng.uniform(lo, hi))
            if i == 9:
                beta = v
            else:
                theta[i] = v
        return theta, beta

    def draw(self, rng: np.random.Generator, nominal: Plant, x0: Sequence[float]) -> Plant:
        """One episode's plant (the nominal one where nothing is randomised)."""
        theta, beta = self._draw_theta(rng, list(nominal.theta), nominal.beta)
        if self.friction is not None:
            f = float(rng.uniform(*self.friction))
            theta[5:9] = [v * f for v in theta[5:9]]
        counts = nominal.counts_per_rev
        if self.counts is not None:
            counts = int(self.counts[int(rng.integers(len(self.counts)))])
        delay = 0 if self.delay is None else int(rng.integers(self.delay[0], self.delay[1] + 1))
        gain = 1.0 if self.gain is None else float(rng.uniform(*self.gain))
        offset = 0.0 if self.offset is None else float(rng.uniform(*self.offset))
        x = [float(v) for v in x0]
        for i, (lo, hi) in sorted(self.state.items()):
            x[i] = float(rng.uniform(lo, hi))
        return Plant(tuple(theta), float(beta), counts, delay, gain, offset, tuple(x))
