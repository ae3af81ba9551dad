"""Opening the configured backend: the simulated plant, or the Sensoray 626
through comedi (furuta_rt.s626).  The one place that maps ``backend.kind``
to a backend object; the loop sees only the C interface (csrc/backend.h)."""

from __future__ import annotations

from typing import Any, Dict, List

from furuta_rt import params
from furuta_rt.core import Backend, SimBackend
from furuta_rt.hw import link, s626

Config = Dict[str, Any]


def open_backend(cfg: Config, starting: bool = False, calibrated: bool = True) -> Backend:
    """The configured backend.  ``starting``: for `run`/`daemon`, which may
    re-create the simulated board (backend.simulated.reset); safe-off and
    the probe never do.  ``calibrated=False`` (safe-off): rig values not set
    yet get stand-ins that do not change the zero-torque code."""
    kind = cfg["backend"]["kind"]
    if kind == "sim":
        return SimBackend(params.plant_params(cfg), cfg["loop"]["period_s"])
    if kind == "link":
        return link.open_backend(cfg)

    return s626.open_backend(
        cfg,
        reset_simulated=starting and cfg["backend"]["simulated"]["reset"],
        calibrated=calibrated,
    )


def virtual_time_ok(cfg: Config) -> bool:
    """Free-run and stepped clocks need a backend whose time is simulated:
    the sim, or the simulated board on its "ticks" clock."""
    b = cfg["backend"]
    if b["kind"] == "link":
        return link.virtual_time_ok(cfg)
    return b["kind"] == "sim" or (
        b["s626"]["library"] == "simulated" and b["simulated"]["time_base"] == "ticks"
    )


def findings(cfg: Config) -> List[Any]:
    """Rig values the configured backend needs (validate.Finding list)."""
    if cfg["backend"]["kind"] == "sim":
        return []
    if cfg["backend"]["kind"] == "link":
        return link.findings(cfg)

    return s626.findings(cfg)
