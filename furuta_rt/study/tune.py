"""Gain tuning to a torque budget, on the sweep machinery.

Minimise an index (MAV{e} by default) over a box of config values subject
to RMS{tau} <= a budget, with every point's config valid as `run` checks
it: for tau_fl that includes the tuning condition Δ2 > κ2 of eq. (66)
(controller.fl.allow_untuned is forced off), so a point that breaks it is
never run and can never be the answer.  A point that trips is infeasible
too.  The optimiser is scipy's differential evolution (seeded, each
generation one batch through :func:`furuta_rt.study.sweep_exec.execute`), over
the logarithm of each value; the answer is the best feasible point that
was actually run, rounded to 4 significant digits when that keeps it
feasible (it is run again to check).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from furuta_rt import config as cfgmod
from furuta_rt import controllers, params
from furuta_rt.config.types import Config
from furuta_rt.engine import checks as validate
from furuta_rt.study.sweep_exec import Row, Stop, execute

OBJECTIVES = ("mav_e", "rms_e", "iae", "ise", "rms_tau")
BOX_FACTOR = 5.0  # default box: nominal / 5 .. nominal * 5


class TuneError(ValueError):
    pass


@dataclass
class Trial:
    values: Dict[str, float]
    row: Row
    feasible: bool
    why: str = ""

    @property
    def objective(self) -> float:
        return float(self.row.get("_objective", math.nan))


@dataclass
class TuneResult:
    best: Optional[Trial]
    baseline: Trial
    trials: List[Trial] = field(default_factory=list)
    keys: List[str] = field(default_factory=list)
    bounds: List[Tuple[float, float]] = field(default_factory=list)
    objective: str = "mav_e"
    budget: float = math.inf


def parse_bounds(
    texts: Sequence[str], keys: Sequence[str], base: Config
) -> List[Tuple[float, float]]:
    """``KEY=LO:HI`` for some keys; the others nominal/5 .. nominal*5."""
    given: Dict[str, Tuple[float, float]] = {}
    for t in texts:
        k, sep, rng = t.partition("=")
        lo_s, sep2, hi_s = rng.partition(":")
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            raise TuneError(
                f"--bounds {t!r}: give KEY=LO:HI, e.g. controller.fl.kp=0.5:8"
            ) from None
        if not (sep and sep2) or k.strip() not in keys:
            raise TuneError(f"--bounds {t!r}: KEY must be one of --keys ({', '.join(keys)})")
        if not 0 < lo < hi:
            raise TuneError(f"--bounds {t!r}: need 0 < LO < HI (the search is over log values)")
        given[k.strip()] = (lo, hi)
    out = []
    for k in keys:
        if k in given:
            out.append(given[k])
        else:
            v = float(cfgmod.get_path(base, k))
            out.append((v / BOX_FACTOR, v * BOX_FACTOR))
    return out


def check_keys(keys: Sequence[str], base: Config) -> None:
    if not keys:
        raise TuneError("--keys: give at least one config key, e.g. controller.fl.kp")
    for k in keys:
        try:
            node = cfgmod.schema_node(k)
        except cfgmod.ConfigError as e:
            raise TuneError(f"--keys {k}: {e.allowed}") from None
        if not isinstance(node, cfgmod.Field) or node.kind != "float":
            raise TuneError(
                f"--keys {k}: a number-valued config key (a {getattr(node, 'kind', 'section')})"
            )
        v = cfgmod.get_path(base, k)
        if v is None or not v > 0:
            raise TuneError(
                f"--keys {k}: its value {v!r} must be > 0 (the search is over log values)"
            )


def point_config(
    base: Config, keys: Sequence[str], values: Sequence[float]
) -> Tuple[Optional[Config], str]:
    """The config of a candidate, or None and why it is not allowed."""
    try:
        cfg = cfgmod.replace(base, {k: float(v) for k, v in zip(keys, values)}, "")
    except cfgmod.ConfigError as e:
        return None, str(e)
    errs = [f for f in validate.findings(cfg) if f.level == "error"]
    if errs:
        return None, "; ".join(str(f.as_error()) for f in errs)
    return cfg, ""


def _violation(base: Config, keys: Sequence[str], values: Sequence[float]) -> float:
    """How far a config-invalid candidate is from the tuning condition (for
    the optimiser's penalty: it then moves towards feasibility)."""
    kind = controllers.get(base.controller.kind)
    if kind.tuning_margin is not None:
        # the candidate is invalid (no config.replace): only what the margin
        # reads, its controller section and theta, with the candidate's values
        prefix, th = f"controller.{kind.name}.", params.theta(base)
        mine = {k[len(prefix) :]: float(v) for k, v in zip(keys, values) if k.startswith(prefix)}
        for k, v in zip(keys, values):
            if k.startswith("model.theta"):
                th[int(k[len("model.theta") :]) - 1] = float(v)
        own: Any = cfgmod.controller_section(base, kind.name)
        section = dataclasses.replace(own, **mine)
        margin = kind.tuning_margin(section, th)
        if margin is not None and not margin > 0:
            return -margin + 1e-3
    return 1.0


def tune(
    base: Config,
    keys: Sequence[str],
    budget_rms_tau: float,
    *,
    objective: str = "mav_e",
    bounds: Optional[List[Tuple[float, float]]] = None,
    seed: int = 1,
    maxiter: int = 25,
    popsize: int = 12,
    workers: int = 1,
    client: Any = None,
    lanes: int = 4,
    progress: Optional[Callable[[int, Optional[Trial]], None]] = None,
    stop: Optional[Stop] = None,
) -> TuneResult:
    """Search the box; see the module docstring.  ``stop``: the caller's stop
    request (a generation under way is cut short and KeyboardInterrupt
    raised)."""
    from scipy.optimize import differential_evolution

    if objective not in OBJECTIVES:
        raise TuneError(f"--objective {objective!r}: one of {', '.join(OBJECTIVES)}")
    kind = controllers.get(base.controller.kind)
    strict = {f"controller.{kind.name}.{k}": v for k, v in kind.strict.items()}
    base = cfgmod.replace(base, strict, "tune's strict values")
    check_keys(keys, base)
    bounds = bounds or parse_bounds([], keys, base)
    trials: List[Trial] = []
    best: List[Optional[Trial]] = [None]

    def evaluate(vals: List[List[float]]) -> List[Trial]:
        cfgs: List[Tuple[int, Config]] = []
        out: List[Optional[Trial]] = []
        for v in vals:
            cfg, why = point_config(base, keys, v)
            if cfg is None:
                out.append(
                    Trial(
                        dict(zip(keys, v)),
                        {"_objective": math.nan, "_penalty": 100.0 + _violation(base, keys, v)},
                        False,
                        why,
                    )
                )
            else:
                cfgs.append((len(out), cfg))
                out.append(None)
        rows, interrupted = execute(cfgs, workers=workers, client=client, lanes=lanes, stop=stop)
        if interrupted:
            raise KeyboardInterrupt
        for i, _ in cfgs:
            r = dict(rows[i])
            v = vals[i]
            obj, tau = r.get(objective, math.nan), r.get("rms_tau", math.nan)
            r["_objective"] = obj
            if r.get("error"):
                t = Trial(dict(zip(keys, v)), {**r, "_penalty": 100.0}, False, r["error"])
            elif r.get("state") == "TRIPPED":
                t = Trial(
                    dict(zip(keys, v)),
                    {**r, "_penalty": 50.0},
                    False,
                    f"tripped ({r.get('trip_cause')})",
                )
            elif not (isinstance(obj, float) and math.isfinite(obj)):
                t = Trial(dict(zip(keys, v)), {**r, "_penalty": 100.0}, False, "no index")
            elif not tau <= budget_rms_tau:
                t = Trial(
                    dict(zip(keys, v)),
                    {**r, "_penalty": 10.0 + (tau - budget_rms_tau)},
                    False,
                    f"RMS{{tau}} = {tau:.4g} N·m over the budget",
                )
            else:
                t = Trial(dict(zip(keys, v)), {**r, "_penalty": obj}, True)
            out[i] = t
        done = [t for t in out if t is not None]
        trials.extend(done)
        for t in done:
            if t.feasible and (best[0] is None or t.objective < best[0].objective):
                best[0] = t
        return done

    baseline = evaluate([[float(cfgmod.get_path(base, k)) for k in keys]])[0]
    lo = np.log([b[0] for b in bounds])
    hi = np.log([b[1] for b in bounds])
    gen = [0]

    def f(xs: np.ndarray) -> np.ndarray:
        vals = np.exp(np.atleast_2d(xs.T if xs.ndim == 2 else xs[None, :]))
        ts = evaluate([list(map(float, row)) for row in vals])
        gen[0] += 1
        if progress:
            progress(gen[0], best[0])
        return np.array([t.row["_penalty"] for t in ts])

    differential_evolution(
        f,
        list(zip(lo, hi)),
        seed=seed,
        maxiter=maxiter,
        popsize=popsize,
        vectorized=True,
        updating="deferred",
        polish=False,
        tol=1e-6,
        init="sobol" if popsize * len(keys) >= 4 else "latinhypercube",
    )
    result = TuneResult(
        best[0], baseline, trials, list(keys), list(bounds), objective, budget_rms_tau
    )
    if best[0] is not None:  # 4 significant digits, if that keeps it feasible
        rounded = [float(f"{v:.4g}") for v in best[0].values.values()]
        t = evaluate([rounded])[0]
        if t.feasible:
            result.best = t
    return result


#: a tuned value within this fraction of its box's (log) width of an edge is "on the edge"
EDGE_FRACTION = 0.02


def edge_notes(
    values: Dict[str, float], keys: Sequence[str], bounds: Sequence[Tuple[float, float]]
) -> List[str]:
    """The tuned values that sit on an edge of the search box (within
    EDGE_FRACTION of its log width): the best may lie outside the box."""
    out = []
    for k, (lo, hi) in zip(keys, bounds):
        v = values.get(k)
        if v is None or not (v > 0):
            continue
        w = math.log(hi) - math.log(lo)
        for edge, name, opt in (
            (lo, "lower", f"{lo / 2:.4g}:{hi:.4g}"),
            (hi, "upper", f"{lo:.4g}:{hi * 2:.4g}"),
        ):
            if abs(math.log(v) - math.log(edge)) <= EDGE_FRACTION * w:
                out.append(
                    f"{k} = {v:g} is on the {name} edge of the search box ({edge:.4g}): the "
                    f"best value may lie outside it; widen it, e.g. --bounds {k}={opt}"
                )
    return out


def snippet(keys: Sequence[str], values: Dict[str, float]) -> Dict[str, Any]:
    """The tuned keys as the nested mapping of a config file."""
    out: Dict[str, Any] = {}
    for k in keys:
        node = out
        parts = k.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = float(values[k])
    return out
