"""`hw calibrate` on the Sensoray 626 (and the simulated board): what the
procedure of :mod:`furuta_rt.hw.calibrate` needs of this backend.  The pulse
is a fraction of backend.s626.tau_max_nm; zero torque is the DAC's zero code
(safe-off, which the board may be driven after)."""

from __future__ import annotations

import time
from typing import Any, Callable, Dict, List, Optional

from furuta_rt import config
from furuta_rt.config.types import Config
from furuta_rt.hw import backends, s626, simboard
from furuta_rt.hw.calport import CalibrationError, Port


def provisional(cfg: Config) -> Config:
    """cfg with signs +1 and placeholders for what calibration measures."""
    s = cfg.backend.s626
    named = s.to_dict()  # the keys by name
    for key in ("amp_gain_a_per_v", "motor_kt_nm_per_a", "tau_max_nm"):
        if named[key] is None:
            raise CalibrationError(
                f"backend.s626.{key} is not set: take it from the data sheet "
                f"({s626.REQUIRED[key]}); the torque pulse needs it"
            )
    changes: Dict[str, Any] = {
        "backend.s626.encoder_signs": [1, 1],
        "backend.s626.torque_sign": 1,
        "backend.s626.pendulum_at_start": "hanging",
        "backend.simulated.start": "hanging",
    }
    if s.counts_per_rev is None:
        changes["backend.s626.counts_per_rev"] = [1000.0, 1000.0]
    return config.replace(cfg, changes, "hw calibrate's provisional values")


class S626Rig:
    """The board opened for calibration (:class:`furuta_rt.hw.calibrate.Rig`)."""

    zero_message = "zero torque written (DAC code 8191)"
    encoder_hint = "backend.s626.encoder_channels"
    tau_max_name = "backend.s626.tau_max_nm"
    reported_counts: Optional[List[int]] = None

    def __init__(self, pcfg: Config) -> None:
        s = pcfg.backend.s626
        self.be = s626.open_backend(pcfg, reset_simulated=pcfg.backend.simulated.reset)
        assert s.tau_max_nm is not None  # provisional() refuses a config without it
        self.tau_max_nm = float(s.tau_max_nm)
        self.virtual = backends.virtual_time_ok(pcfg)
        self.clock: Callable[[], float] = time.monotonic
        if s.library == "simulated":  # its own clock (it may run on the reads)
            board = simboard.SimBoard(simboard.state_path_for(s.device))
            self.clock = lambda: board.state().sim_time_s

    def counts(self) -> List[int]:
        self.be.read_positions()
        c, _ = self.be.counts()
        return [int(c[0]), int(c[1])]

    def drive(self, tau_nm: float) -> List[int]:
        self.be.write(tau_nm)
        return self.counts()

    def zero(self) -> None:
        self.be.safe_off()

    def safe_off(self) -> None:
        self.be.safe_off()

    def pulse_problem(self, travel_rad: float) -> Optional[str]:
        return None

    def notes(self) -> List[str]:
        return []

    def close(self) -> None:
        pass  # the board is closed with its wrapper


def _snippet_extra(cfg: Config, pendulum_at_start: str) -> List[str]:
    """The simulated board starts its pendulum where pendulum_at_start says
    (hw/s626.py refuses the two apart)."""
    if cfg.backend.s626.library != "simulated":
        return []
    return ["  simulated:", f"    start: {pendulum_at_start}"]


PORT = Port(section="s626", provisional=provisional, open=S626Rig, snippet_extra=_snippet_extra)
