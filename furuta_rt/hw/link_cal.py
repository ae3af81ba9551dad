"""`hw calibrate` over the serial link (a board per docs/firmware.md, or
the emulated device): what the procedure of :mod:`furuta_rt.hw.calibrate`
needs of this backend.

* Encoders outside the loop: a zero command with the amplifier enable off,
  and its answer (the sample carries both counts).
* The pulse: one command a period with ENABLE, as the loop sends them (the
  board's watchdog, clamp and arm limit hold throughout); the pulse's 100 %
  is the clamp the board reports at the handshake.  Zero between steps: a
  zero command with ENABLE off (the board disarms); for good: the link's
  safe-off, after which the backend sends no enable again.
* The board reports its counts per revolution: a hand turn must agree.
* Its arm limit counts from where the board booted: after the arm's turn
  the arm goes back before the pulse (:meth:`LinkRig.pulse_problem`).
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Dict, List, Optional

from furuta_rt import config
from furuta_rt.config.types import Config
from furuta_rt.core import CoreError
from furuta_rt.hw import link
from furuta_rt.hw.calport import HANGING_AT_REST, CalibrationError, Port

#: how long an answer to a command outside the loop may take on the wall clock, s
ANSWER_S = 0.02


def provisional(cfg: Config) -> Config:
    """cfg with signs +1, the board's own counts taken, the pendulum hanging."""
    changes: Dict[str, Any] = {
        "backend.link.encoder_signs": [1, 1],
        "backend.link.torque_sign": 1,
        "backend.link.counts_per_rev": None,  # what the board reports; the turns check it
        "backend.link.pendulum_at_start": "hanging",
    }
    if cfg.backend.link.emulated.enabled:  # its plant starts hanging at rest
        changes.update(HANGING_AT_REST)
    return config.replace(cfg, changes, "hw calibrate's provisional values")


class LinkRig:
    """The link opened for calibration (:class:`furuta_rt.hw.calibrate.Rig`)."""

    zero_message = "zero output, amplifier enable off"
    encoder_hint = "its wiring to the board (docs/firmware.md, Wiring)"

    def __init__(self, pcfg: Config, sleep: Callable[[float], None] = time.sleep) -> None:
        self.be = link.open_backend(pcfg)
        i = self.be.ident()
        self.ident = i
        self.tau_max_nm = float(i["output_max_nm"])
        self.tau_max_name = f"the board's output clamp ({i['output_max_nm']:g} N·m)"
        self.reported_counts: Optional[List[int]] = list(i["counts_per_rev"])
        self.virtual = self.be.virtual
        self.period_s = float(pcfg.loop.period_s)
        self._ticks = 0
        self._sleep = sleep
        self._off = False  # safe-off sent: no enable again, no more commands
        self._last = self.be.counts()

    def _io(self, what: str, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except CoreError as e:
            detail = self.be.trip_detail() or "a link fault"
            raise CalibrationError(
                f"the link failed ({detail}) while it {what}: {e}; the board's output is "
                "off (its watchdog drops it without commands)"
            ) from None

    def _write(self, tau_nm: float) -> None:
        self._io("sent a command", lambda: self.be.write(tau_nm))
        self._ticks += 1

    def _read(self) -> List[int]:
        self._io("read a sample", self.be.read)
        self._last = self.be.counts()
        return list(self._last)

    def counts(self) -> List[int]:
        """A zero command (enable off) and its answer; asked again when the
        answer came too late to be this one's (a missed frame)."""
        if self._off:
            raise CalibrationError("the link is off (safe-off): nothing more is read")
        for _ in range(5):
            missed = self.be.stats()["missed"]
            self._write(0.0)
            if not self.virtual:
                self._sleep(ANSWER_S)
            c = self._read()
            if self.be.stats()["missed"] == missed:
                return c
        raise CalibrationError(
            f"the board did not answer 5 commands within {ANSWER_S * 1e3:g} ms: "
            "check the link (hw probe)"
        )

    def drive(self, tau_nm: float) -> List[int]:
        if self.virtual:  # each command is one period of the device's plant
            self._write(tau_nm)
            return self._read()
        c = self._read()  # the answer to the last period's command
        self._write(tau_nm)
        return c

    def clock(self) -> float:
        return self._ticks * self.period_s if self.virtual else time.monotonic()

    def zero(self) -> None:
        if not self._off:  # after safe-off the board is off for good already
            self.counts()

    def safe_off(self) -> None:
        self._off = True
        self.be.safe_off()

    def pulse_problem(self, travel_rad: float) -> Optional[str]:
        lim = float(self.ident["arm_limit_rad"])
        c = self.counts()
        q1 = c[0] * 2 * math.pi / self.ident["counts_per_rev"][0]  # as the board sees it
        if lim <= 0 or abs(q1) + travel_rad < lim:
            return None
        if travel_rad >= lim:
            return (
                f"calibrate.max_travel_rad {travel_rad:g} is not below the board's own arm "
                f"limit ±{lim:g} rad: lower it"
            )
        return (
            f"The arm is {q1:+.2f} rad from where the board started, and the board's own arm "
            f"limit is ±{lim:g} rad from there (the pulse may move it {travel_rad:g} rad): "
            "turn the arm back to where it was before the arm's turn"
        )

    def notes(self) -> List[str]:
        return [
            "the board counts from where the joints were when it booted: before a run, "
            "reset it (or replug it) with the arm at its mark and the pendulum hanging at rest"
        ]

    def close(self) -> None:
        self.be.close()


PORT = Port(section="link", provisional=provisional, open=LinkRig)
