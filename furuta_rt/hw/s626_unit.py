"""The Sensoray 626 as a backend unit (hw/backends.py): what the rest of the
package may ask of it.  The board itself: :mod:`furuta_rt.hw.s626` (rig
values, the backend, the probe) and csrc/backend_s626.c; its calibration:
:mod:`furuta_rt.hw.s626_cal` (the procedure: :mod:`furuta_rt.hw.calibrate`)."""

from __future__ import annotations

import math
import os
from typing import Any, Dict, List, Optional

from furuta_rt.config.findings import Finding
from furuta_rt.config.types import Config
from furuta_rt.hw import s626, s626_cal
from furuta_rt.hw.backends import BackendKind


def _simulated(cfg: Config) -> bool:
    return cfg.backend.s626.library == "simulated"


def _open(cfg: Config, starting: bool, calibrated: bool) -> s626.S626Backend:
    reset = starting and cfg.backend.simulated.reset
    return s626.open_backend(cfg, reset_simulated=reset, calibrated=calibrated)


def _resolution(cfg: Config) -> List[float]:
    cpr = cfg.backend.s626.counts_per_rev
    if cpr is None:  # not calibrated yet: the checks refuse to start then
        return [0.0, 0.0]
    return [2.0 * math.pi / float(c) for c in cpr]


def _virtual_time(cfg: Config) -> bool:
    """The simulated board on its "ticks" clock."""
    return _simulated(cfg) and cfg.backend.simulated.time_base == "ticks"


def _findings(cfg: Config, purpose: str) -> List[Finding]:
    out: List[Finding] = []
    dev = cfg.backend.s626.device
    if purpose == "check" and not _simulated(cfg) and not os.path.exists(dev):
        out.append(
            Finding(
                "warning",
                "backend.s626.device",
                dev,
                "a comedi device of this machine: it does not exist here, so `run` "
                "and `daemon` would not open the backend (is the s626 driver "
                "loaded: modprobe s626? is this the rig?)",
            )
        )
    return out + s626.findings(cfg)


def _hanging_start(cfg: Config) -> Dict[str, Any]:
    out: Dict[str, Any] = {"backend.simulated.start": "hanging"}
    if _simulated(cfg):
        out["backend.s626.pendulum_at_start"] = "hanging"
    return out


def _hanging_start_problem(cfg: Config) -> Optional[str]:
    if _simulated(cfg) or cfg.backend.s626.pendulum_at_start == "hanging":
        return None
    return (
        "backend.s626.pendulum_at_start: identification needs 'hanging' (the "
        "pendulum hangs at rest when the backend opens)"
    )


class _BoardRig:
    """The sim verbs on the simulated board's state file (hw/simboard.py),
    which the daemon's backend reads through comedi (hw/backends.py SimRig)."""

    def __init__(self, cfg: Config) -> None:
        from furuta_rt.hw import simboard

        self._board = simboard.SimBoard(simboard.state_path_for(cfg.backend.s626.device))

    def place(self, x: List[float]) -> None:
        self._board.set_plant_state(x)

    def push(self, tau_arm_nm: float, tau_pend_nm: float, seconds: float) -> None:
        if max(abs(tau_arm_nm), abs(tau_pend_nm)) > 10:
            raise ValueError("disturb on the simulated board: |tau| <= 10 N·m")
        self._board.push(tau_arm_nm, tau_pend_nm, seconds)

    def hold(self, q1: Optional[float], q2: Optional[float]) -> None:
        self._board.hold(q1, q2)

    def release(self) -> None:
        self._board.release()

    def stall(self, seconds: float) -> None:
        raise ValueError(
            "stall is for backend.kind: sim; the simulated board fails the way a "
            "board does (furuta_rt.hw.simboard: inject_insn_fail, inject_vanish)"
        )

    def end_push(self) -> None:
        pass  # the board times its pushes itself

    def held_push(self, tau_arm_nm: float, tau_pend_nm: float) -> None:
        raise ValueError(
            "plant.push needs backend.kind: sim (the simulated board times a push "
            "in seconds, not ticks)"
        )


def _sim_rig(cfg: Config, be: Any) -> Optional[_BoardRig]:
    """The simulated board, daemon or not (its state outlives processes)."""
    return _BoardRig(cfg) if _simulated(cfg) else None


def _probe_errors(cfg: Config) -> List[Finding]:
    """The board's findings but the rig values the probe is there to find."""
    uncalibrated = {f"backend.s626.{k}" for k in s626.missing_rig_values(cfg)}
    return [f for f in s626.findings(cfg) if f.level == "error" and f.path not in uncalibrated]


KIND = BackendKind(
    name="s626",
    label=lambda cfg: "backend s626",
    open=_open,
    resolution_rad=_resolution,
    virtual_time=_virtual_time,
    drives_hardware=lambda cfg: not _simulated(cfg),
    needs_heartbeat=True,
    batchable=False,
    timed_io=True,  # comedi instructions: the board's I/O is the tick's largest wait
    findings=_findings,
    hanging_start=_hanging_start,
    hanging_start_problem=_hanging_start_problem,
    read_lag_ticks=lambda cfg: 1 if cfg.backend.s626.io == "combined" else 0,
    probe=s626.probe,
    probe_errors=_probe_errors,
    calibrate=s626_cal.PORT,
    sim_rig=_sim_rig,
)
