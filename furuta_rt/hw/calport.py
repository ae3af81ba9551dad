"""The interface between `hw calibrate`'s one procedure
(:mod:`furuta_rt.hw.calibrate`) and the backend units: a unit declares a
:class:`Port` (``BackendKind.calibrate``) that opens a :class:`Rig`.  Kept
apart so that the registry (hw/backends.py) can name it without importing
the procedure."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, List, Optional, Protocol

from furuta_rt.config.types import Config

#: the simulated plant hanging at rest (a calibration's provisional start)
HANGING_AT_REST = {
    "plant.initial_state.q1_rad": 0.0,
    "plant.initial_state.q2_rad": math.pi,
    "plant.initial_state.dq1_rad_s": 0.0,
    "plant.initial_state.dq2_rad_s": 0.0,
}


class CalibrationError(Exception):
    """The procedure cannot go on; zero torque has been written."""


class Rig(Protocol):
    """A backend opened for calibration (signs +1), as its unit gives it."""

    #: the pulse's 100 % (N·m) and its name in messages
    tau_max_nm: float
    tau_max_name: str
    #: its time is simulated: the pulse does not sleep between periods
    virtual: bool
    #: [arm, pendulum] counts per revolution the board reports (None: it does not)
    reported_counts: Optional[List[int]]
    #: what "zero" is on this backend, for the first prompt
    zero_message: str
    #: what to check when an encoder does not count
    encoder_hint: str

    def counts(self) -> List[int]:
        """Both encoders now, outside the loop, at zero torque."""

    def drive(self, tau_nm: float) -> List[int]:
        """One period of the pulse: apply tau_nm (0: zero), the counts."""

    def clock(self) -> float:
        """The rig's time, s (a simulation's own clock where it has one)."""

    def zero(self) -> None:
        """Zero torque; the rig may be driven again."""

    def safe_off(self) -> None:
        """Zero torque for good (also what a stop signal writes)."""

    def pulse_problem(self, travel_rad: float) -> Optional[str]:
        """Why a pulse moving the arm up to travel_rad cannot go now (what to
        do about it), or None."""

    def notes(self) -> List[str]:
        """What the snippet should say of this backend, after the procedure."""

    def close(self) -> None: ...


@dataclass(frozen=True)
class Port:
    """What a backend unit declares for `hw calibrate`."""

    #: the snippet goes under backend.<section>
    section: str
    #: the config with signs +1 and stand-ins for what calibration measures;
    #: raises CalibrationError for what the procedure needs but is not set
    provisional: Callable[[Config], Config]
    #: open the backend (the provisional config) for calibration
    open: Callable[[Config], Rig]
    #: more snippet lines (whole sections) from the config and the measured
    #: pendulum_at_start, e.g. the simulated board's own start kept in step
    snippet_extra: Callable[[Config, str], List[str]] = lambda cfg, pendulum_at_start: []
