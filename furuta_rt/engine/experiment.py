"""One experiment: build its loop from a config, and judge how it ended.

Every way of running an experiment goes through here: ``furuta-rt run`` in
real time (through the supervisor, :func:`furuta_rt.runtime.run.realtime`)
and in free-run (:func:`free_run`), the daemon's supervisor, the benchmarks
and the report.  :func:`build_loop` is the one place that turns a config and
a backend into a loop; :func:`judge` the one place that turns a run's
records into its indexes and its end state.

End states (:data:`END_STATES`): ``COMPLETED`` (control stayed engaged up to
``experiment.duration_s``), ``TRIPPED`` (a hard limit or fault latched zero
torque), ``STOPPED`` (stopped before the end: a signal, ``stop``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Optional

import numpy as np

from furuta_rt import config, params
from furuta_rt.config.types import Config
from furuta_rt.core import Backend, Loop, lib
from furuta_rt.engine import metrics, swingup
from furuta_rt.hw import backends

COMPLETED, TRIPPED, STOPPED = "COMPLETED", "TRIPPED", "STOPPED"
END_STATES = (COMPLETED, TRIPPED, STOPPED)


@dataclass
class RunResult:
    records: np.ndarray
    indexes: Dict[str, Any]
    sim_wall_s: float
    loop: Dict[str, Any] = field(default_factory=dict)
    trip_cause: str = "none"
    state: str = COMPLETED  #: one of END_STATES
    log_path: Optional[str] = None
    #: what the backend reported of itself (Backend.report), under its own
    #: keys: the serial link's round trips and missed frames under ``link``
    backend: Dict[str, Any] = field(default_factory=dict)


def build_loop(cfg: Config, backend: Optional[Backend] = None) -> Loop:
    """The loop of a config over its backend (opened here unless given), not
    yet armed: zero torque until it is."""
    if backend is None:
        backend = backends.open_backend(cfg, starting=True)
    return Loop(params.loop_params(cfg), params.safety_params(cfg), backend)


def run_window(cfg: Config, recs: np.ndarray) -> np.ndarray:
    """The engaged ticks of an experiment, t in [0, duration_s] (without the
    swing-up before the first catch, whose t is 0)."""
    dur = cfg.experiment.duration_s
    before_catch = ((recs["flags"] & lib.FR_RECF_SWINGUP) != 0) & (recs["t"] == 0)
    return recs[(recs["state"] == lib.FR_STATE_ENGAGED) & (recs["t"] <= dur + 1e-9) & ~before_catch]


def end_state(cfg: Config, recs: np.ndarray, trip_cause: str = "none") -> str:
    """COMPLETED, TRIPPED or STOPPED (see the module's doc)."""
    if trip_cause != "none" or (len(recs) and (recs["state"] == lib.FR_STATE_TRIPPED).any()):
        return TRIPPED
    run = run_window(cfg, recs)
    if len(run) and run["t"][-1] >= cfg.experiment.duration_s - 1e-9:
        return COMPLETED
    return STOPPED


def batch_end_state(r: Any) -> str:
    """The end state of one ``fr_batch_result`` (csrc/batch.c, a sweep's
    point): the one :func:`end_state` gives the free-run of its experiment,
    which batch.c arms before its first tick and runs to its last."""
    if r.trip_cause != lib.FR_TRIP_NONE or r.state == lib.FR_STATE_TRIPPED:
        return TRIPPED
    if r.su_run:  # from the catch, and maybe let down (DISARMED) after
        return COMPLETED if r.completed else STOPPED
    return COMPLETED if r.state == lib.FR_STATE_ENGAGED else STOPPED


def judge(
    cfg: Config,
    recs: np.ndarray,
    trip_cause: str,
    wall_s: float,
    loop: Optional[Dict[str, Any]] = None,
    log_path: Optional[str] = None,
    backend: Optional[Dict[str, Any]] = None,
) -> RunResult:
    """The indexes over the configured window and the end state of a run."""
    t1, t2 = cfg.experiment.window_s
    return RunResult(
        recs,
        safe_indexes(run_window(cfg, recs), t1, t2),
        wall_s,
        loop=loop or {},
        trip_cause=trip_cause,
        state=end_state(cfg, recs, trip_cause),
        log_path=log_path,
        backend=backend or {},
    )


def free_run(cfg: Config) -> RunResult:
    """All N + 1 ticks in one call into C, as fast as the machine goes.

    The heartbeat check is off here: no supervisor runs alongside a free-run
    simulation, and the loop is not paced by a clock it could miss."""
    cfg = config.replace(cfg, {"safety.heartbeat_timeout_s": 0.0}, "a free run")
    loop = build_loop(cfg)
    loop.arm()
    if cfg.arming.mode == "swing_up":
        recs, wall = swingup.free_run(cfg, loop)
    else:
        recs, wall = loop.run(params.n_ticks(cfg))
    return judge(cfg, recs, loop.trip_cause, wall, backend=loop.backend.report())


def safe_indexes(recs: np.ndarray, t1: float, t2: float) -> Dict[str, Any]:
    """The indexes, or NaNs when the run ended (tripped) before the window."""
    try:
        return metrics.run_indexes(recs, t1, t2)
    except ValueError:
        nan = float("nan")
        return {
            "mav_e": nan,
            "rms_e": nan,
            "rms_tau": nan,
            "iae": nan,
            "ise": nan,
            "iae_fit": {"m": nan, "b": nan},
            "ise_fit": {"m": nan, "b": nan},
            "window": [t1, t2],
            # what the indexes would be of: the hardware path (the simulated board
            # too) has measured positions only, so never "true" by default there
            "positions": "measured" if metrics.uses_measured(recs) else "true",
        }


def summary(result: RunResult) -> Dict[str, Any]:
    out: Dict[str, Any] = dict(result.indexes)
    out["sim_wall_s"] = result.sim_wall_s
    out["ticks"] = int(len(result.records))
    out["state"] = result.state
    out["trip_cause"] = result.trip_cause
    if result.loop:
        # the histograms (furuta_rt.runtime.timing) are the summary's own section; a
        # free-run has no clock, so no timing
        out["loop"] = {k: v for k, v in result.loop.items() if k != "timing"}
        if "timing" in result.loop:
            out["timing"] = result.loop["timing"]
    out.update(result.backend)  # e.g. the serial link's "link"
    return out
