"""The simulated plant as a backend (csrc/backend_sim.c): the C plant
(csrc/plant.c) behind the backend interface, on virtual time."""

from __future__ import annotations

import math
from typing import Any, Dict, List, Sequence

import numpy as np

from furuta_rt.config.findings import Finding
from furuta_rt.core import Backend, check, ffi, lib
from furuta_rt.hw import plant
from furuta_rt.hw.backends import BackendKind

Config = Dict[str, Any]


class SimBackend(Backend):
    """The C plant behind the backend interface."""

    def __init__(self, plant: Any, period_s: float) -> None:
        out = ffi.new("fr_backend **")
        check(
            lib.fr_sim_open(plant, float(period_s), out),
            "open sim backend",
            "check plant.substeps >= 1, plant.tau_max_nm > 0 and loop.period_s > 0",
        )
        self._ptr = ffi.gc(out[0], lib.fr_backend_close)

    def disturb(self, tau_arm_nm: float = 0.0, tau_pend_nm: float = 0.0) -> None:
        check(lib.fr_sim_disturb(self._ptr, tau_arm_nm, tau_pend_nm), "disturb")

    def stall(self, seconds: float) -> None:
        """The next read blocks this long (fault injection: a stuck driver)."""
        check(lib.fr_sim_stall(self._ptr, seconds), "stall", "0 <= seconds <= 60")

    @property
    def state(self) -> np.ndarray:
        x = ffi.new("double[4]")
        check(lib.fr_sim_get_state(self._ptr, x), "sim state")
        return np.array(list(x))

    @state.setter
    def state(self, x: Sequence[float]) -> None:
        check(lib.fr_sim_set_state(self._ptr, list(map(float, x))), "sim state")


# ---- the unit (hw/backends.py) ------------------------------------------------


def _open(cfg: Config, starting: bool, calibrated: bool) -> SimBackend:
    return SimBackend(plant.plant_params(cfg), cfg["loop"]["period_s"])


def _resolution(cfg: Config) -> List[float]:
    c = int(cfg["plant"]["counts_per_rev"])
    return [2.0 * math.pi / c if c > 0 else 0.0] * 2


def _findings(cfg: Config, purpose: str) -> List[Finding]:
    tau, sat = cfg["safety"]["tau_max_nm"], cfg["plant"]["tau_max_nm"]
    if tau <= sat:
        return []
    return [
        Finding(
            "warning",
            "safety.tau_max_nm",
            tau,
            f"<= plant.tau_max_nm = {sat:g} (the simulated amplifier saturates first)",
        )
    ]


KIND = BackendKind(
    name="sim",
    label=lambda cfg: "simulated rig",
    open=_open,
    resolution_rad=_resolution,
    virtual_time=lambda cfg: True,
    drives_hardware=lambda cfg: False,
    needs_heartbeat=False,
    batchable=True,
    findings=_findings,
)
