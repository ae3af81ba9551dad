"""One experiment on the simulated rig: build the loop from a config, run it,
and compute the paper's indexes.  Used by ``furuta-rt run`` and the report.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict

import numpy as np

from . import metrics, params
from .core import Loop

Config = Dict[str, Any]


@dataclass
class RunResult:
    records: np.ndarray
    indexes: Dict[str, Any]
    sim_wall_s: float
    loop: Dict[str, Any] = field(default_factory=dict)
    trip_cause: str = "none"
    state: str = "DISARMED"


def build_sim(cfg: Config) -> Loop:
    """A loop over the configured simulated backend (the C plant, or the
    simulated board on its "ticks" clock), not yet armed."""
    from . import backends

    backend = backends.open_backend(cfg, starting=True)
    return Loop(params.loop_params(cfg), params.safety_params(cfg), backend)


def free_run(cfg: Config) -> RunResult:
    """All N + 1 ticks in one call into C, as fast as the machine goes.

    The heartbeat check is off here: no supervisor runs alongside a free-run
    simulation, and the loop is not paced by a clock it could miss."""
    cfg = {**cfg, "safety": {**cfg["safety"], "heartbeat_timeout_s": 0.0}}
    loop = build_sim(cfg)
    loop.arm()
    if cfg["arming"]["mode"] == "swing_up":
        from . import swingup

        recs, wall = swingup.free_run(cfg, loop)
    else:
        recs, wall = loop.run(params.n_ticks(cfg))
    t1, t2 = cfg["experiment"]["window_s"]
    return RunResult(recs, safe_indexes(recs, t1, t2), wall,
                     trip_cause=loop.trip_cause, state=loop.state)


def safe_indexes(recs: np.ndarray, t1: float, t2: float) -> Dict[str, Any]:
    """The indexes, or NaNs when the run ended (tripped) before the window."""
    try:
        return metrics.run_indexes(recs, t1, t2)
    except ValueError:
        nan = float("nan")
        return {"mav_e": nan, "rms_e": nan, "rms_tau": nan, "iae": nan, "ise": nan,
                "iae_fit": {"m": nan, "b": nan}, "ise_fit": {"m": nan, "b": nan},
                "window": [t1, t2]}


def summary(result: RunResult) -> Dict[str, Any]:
    out: Dict[str, Any] = dict(result.indexes)
    out["sim_wall_s"] = result.sim_wall_s
    out["ticks"] = int(len(result.records))
    out["state"] = result.state
    out["trip_cause"] = result.trip_cause
    if result.loop:
        out["loop"] = result.loop
    return out


