"""The simulated plant as a backend (csrc/backend_sim.c): the C plant
(csrc/plant.c) behind the backend interface, on virtual time."""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from furuta_rt.config.findings import Finding
from furuta_rt.config.types import Config
from furuta_rt.core import Backend, check, ffi, lib
from furuta_rt.hw import plant
from furuta_rt.hw.backends import BackendKind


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

    def hold(self, q1: Optional[float] = None, q2: Optional[float] = None) -> None:
        """A hand holds the arm at q1 and/or the pendulum at q2 (rad), at rest,
        from the next tick on; None: that joint is free (both None: let go)."""
        mask = (0 if q1 is None else 1) | (0 if q2 is None else 2)
        q = [0.0 if q1 is None else float(q1), 0.0 if q2 is None else float(q2)]
        check(lib.fr_sim_hold(self._ptr, mask, q), "hold", "finite angles in rad")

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


class _Rig:
    """The sim verbs on the open C plant (hw/backends.py SimRig)."""

    def __init__(self, be: SimBackend) -> None:
        self._be = be

    def place(self, x: List[float]) -> None:
        self._be.state = x

    def push(self, tau_arm_nm: float, tau_pend_nm: float, seconds: float) -> None:
        self._be.disturb(tau_arm_nm, tau_pend_nm)

    def hold(self, q1: Optional[float], q2: Optional[float]) -> None:
        self._be.hold(q1, q2)

    def release(self) -> None:
        self._be.hold()

    def stall(self, seconds: float) -> None:
        self._be.stall(seconds)

    def end_push(self) -> None:
        self._be.disturb(0.0, 0.0)  # the C plant holds a push until told

    def held_push(self, tau_arm_nm: float, tau_pend_nm: float) -> None:
        self._be.disturb(tau_arm_nm, tau_pend_nm)  # taken at the next write


def _model_run(cfg: Config) -> Dict[str, Any]:
    """The C plant with the controllers' model (plant.model.* null), exact
    encoders and an amplifier that does not saturate before the safety clamp."""
    out: Dict[str, Any] = {f"plant.model.{k}": None for k in cfg.plant.model.to_dict()}
    out["plant.counts_per_rev"] = 0
    out["plant.tau_max_nm"] = max(cfg.plant.tau_max_nm, cfg.safety.tau_max_nm)
    return out


def _sim_rig(cfg: Config, be: Optional[Backend]) -> Optional[_Rig]:
    """The C plant lives in the daemon's process: without it, no rig."""
    return _Rig(be) if isinstance(be, SimBackend) else None


def _open(cfg: Config, starting: bool, calibrated: bool) -> SimBackend:
    return SimBackend(plant.plant_params(cfg), cfg.loop.period_s)


def _resolution(cfg: Config) -> List[float]:
    c = int(cfg.plant.counts_per_rev)
    return [2.0 * math.pi / c if c > 0 else 0.0] * 2


def _findings(cfg: Config, purpose: str) -> List[Finding]:
    tau, sat = cfg.safety.tau_max_nm, cfg.plant.tau_max_nm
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
    sim_rig=_sim_rig,
    plant_substeps=lambda cfg: int(cfg.plant.substeps),
    model_run=_model_run,
)
