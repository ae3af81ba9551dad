"""The guided calibration of a rig (``furuta-rt hw calibrate``), on any
backend whose unit declares a :class:`~furuta_rt.hw.calport.Port`
(``BackendKind.calibrate``): the Sensoray 626 (:mod:`furuta_rt.hw.s626_cal`)
and the serial link (:mod:`furuta_rt.hw.link_cal`).

Steps, each announced through ``prompt`` and waited for through ``wait``
(both injectable, so a test drives them on the simulated board or the
emulated device):

1. rest: the pendulum hangs at rest, the arm still; both counters read.
2. arm_turn: the user turns the arm one full revolution counter-clockwise
   (seen from above, Fig. 1) back to its mark: the count difference gives
   the arm's counts per revolution and its sign (q1 grows counter-clockwise).
3. pendulum_turn: the same for the pendulum, one revolution clockwise (seen
   facing the arm's end, Fig. 1: q2 grows clockwise).
4. hanging: the pendulum hangs at rest again: its zero (q2 = pi there,
   ``pendulum_at_start: hanging``) and how far the rest moved.
5. arm_back (only where the backend asks for it, :meth:`Rig.pulse_problem`:
   a board whose own arm limit counts from where it booted): the arm back.
6. pulse: with the arm free, a torque pulse of calibrate.pulse_fraction x
   the backend's torque limit (:attr:`Rig.tau_max_nm`) for calibrate.pulse_s;
   the arm's answer gives the torque sign (and how far it moved against the
   config's model's prediction: a rough check of the amplifier gain x Kt).
   Zero torque is written after the pulse, on every error and at the end,
   and at once on every terminating signal (:mod:`furuta_rt.safestop`).

A board that reports its counts per revolution (the link's handshake) must
count what it reports: a hand turn that disagrees is refused.  The backend
is opened with encoder signs and torque sign +1 (the measured signs are
absolute), so nothing here needs the values it measures.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence

from furuta_rt import config, safestop
from furuta_rt.config.types import Calibrate, Config
from furuta_rt.hw import backends, plant
from furuta_rt.hw.calport import HANGING_AT_REST, CalibrationError, Port, Rig
from furuta_rt.hw.sim import SimBackend

#: counts per revolution of common encoders after 1x, 2x or 4x decoding
COMMON_COUNTS = (
    256,
    360,
    400,
    500,
    512,
    1000,
    1024,
    1250,
    2000,
    2048,
    2500,
    4000,
    4096,
    5000,
    8000,
    8192,
    10000,
    16384,
    20000,
)


@dataclass
class Result:
    encoder_signs: List[int]
    counts_per_rev: List[float]
    counts_measured: List[int]
    torque_sign: int
    pendulum_at_start: str = "hanging"
    hanging_offset_rad: float = 0.0
    arm_response_rad: float = 0.0
    predicted_response_rad: float = math.nan
    notes: List[str] = field(default_factory=list)
    #: the snippet goes under backend.<section> (Port.section)
    section: str = "s626"


def nominal_counts(measured: int) -> float:
    """The common encoder resolution within 2 % of a hand-turned count, else
    the count itself (a turn by hand ends a few counts off its mark)."""
    m = abs(measured)
    best = min(COMMON_COUNTS, key=lambda c: abs(c - m))
    return float(best if abs(best - m) <= 0.02 * best else m)


def _turn(
    rig: Rig,
    c0: List[int],
    joint: int,
    name: str,
    direction: str,
    prompt: Callable[[str], None],
    wait: Callable[[str, str], Any],
    step: str,
) -> int:
    wait(
        step,
        f"Turn the {name} by hand exactly one full revolution {direction} and back "
        f"to its mark, let it rest, then press Enter",
    )
    c1 = rig.counts()
    d = int(c1[joint] - c0[joint])
    other = int(c1[1 - joint] - c0[1 - joint])
    prompt(
        f"  {name}: {d:+d} counts for one revolution {direction}"
        + (f" (the other joint moved {other:+d} counts)" if other else "")
    )
    if abs(d) < 16:
        raise CalibrationError(
            f"the {name} encoder counted {d:+d} for a full turn: check its "
            f"cable and {rig.encoder_hint}"
        )
    return d


def port_of(cfg: Config) -> Port:
    """The configured backend's calibration, or why it has none."""
    port = backends.of(cfg).calibrate
    if port is None:
        with_cal = [k.name for k in backends.registry().values() if k.calibrate is not None]
        raise CalibrationError(
            f"backend.kind {cfg.backend.kind} has no wiring to find (one of: {', '.join(with_cal)})"
        )
    return port


def taken_counts(name: str, measured: int, reported: Optional[int]) -> float:
    """The counts per revolution a hand turn stands for: the board's own
    figure when it reports one (refused when the turn disagrees with it by
    more than a hand turn's 2 %), else the nearest common resolution."""
    if reported is None:
        return nominal_counts(measured)
    m = abs(measured)
    if abs(m - reported) <= 0.02 * reported:
        return float(reported)
    raise CalibrationError(
        f"the {name} encoder counted {m} for one revolution, but the board reports "
        f"{reported} counts per revolution (the host turns counts into angles with the "
        f"board's figure: every {name} angle would be {m / reported:.3g} x the true one); "
        "the firmware is built for another encoder or decoding, or the turn was not one "
        "revolution: fix the board's counts (docs/firmware.md) or repeat the turn"
    )


def run(
    cfg: Config,
    prompt: Callable[[str], None],
    wait: Callable[[str, str], Any],
    pulse_fraction: Optional[float] = None,
    sleep: Callable[[float], None] = time.sleep,
) -> Result:
    """The whole procedure; always ends with zero torque."""
    port = port_of(cfg)
    cc = cfg.calibrate
    frac = cc.pulse_fraction if pulse_fraction is None else pulse_fraction
    pcfg = port.provisional(cfg)
    # every terminating signal: zero torque at once, then StopSignal (docs/safety.md)
    stack = contextlib.ExitStack()
    guard = stack.enter_context(safestop.torque_guard())
    try:
        rig = port.open(pcfg)
    except BaseException:
        stack.close()
        raise
    guard.zero = rig.safe_off
    try:
        if not 0 < frac <= 0.5:
            raise CalibrationError(
                f"pulse fraction {frac:g}: allowed 0 < fraction <= 0.5 of {rig.tau_max_name}"
            )
        rig.zero()
        prompt(f"furuta-rt hw calibrate: {rig.zero_message}.")
        res = _measure(rig, prompt, wait)
        res.section = port.section
        sec = config.backend_section(cfg, port.section)
        said = sec.counts_per_rev if sec is not None else None
        if isinstance(said, tuple) and list(said) != list(res.counts_per_rev):
            res.notes.append(f"the config said counts_per_rev {list(said)}: replace it")
        problem = rig.pulse_problem(cc.max_travel_rad)
        if problem is not None:
            wait("arm_back", f"{problem}, then press Enter")
            problem = rig.pulse_problem(cc.max_travel_rad)
            if problem is not None:
                raise CalibrationError(problem)
        tau = frac * rig.tau_max_nm
        wait(
            "pulse",
            f"The arm must be free to turn. Press Enter to apply {tau:.3g} N·m "
            f"for {cc.pulse_s:g} s",
        )
        res.torque_sign, res.arm_response_rad, cut = _pulse(
            rig, pcfg.loop.period_s, tau, cc, res.encoder_signs, res.counts_per_rev, sleep
        )
        prompt(
            f"  the arm moved {math.degrees(res.arm_response_rad):+.2f} deg for a pulse of "
            f"{tau:+.3g} N·m: torque sign {res.torque_sign:+d}"
        )
        if cut:
            res.notes.append(
                "the pulse was cut at calibrate.max_travel_rad: no estimate of "
                "the torque scale (lower the pulse fraction for one)"
            )
        else:
            res.predicted_response_rad = predicted_response(cfg, tau, cc)
            ratio = abs(res.arm_response_rad) / res.predicted_response_rad
            res.notes.append(
                f"the arm moved {ratio:.2f} x what the config's model predicts "
                "for the pulse (amplifier gain x Kt against the model's inertia "
                "and friction; identification absorbs a gain error into theta)"
            )
        res.notes += rig.notes()
        return res
    finally:
        try:
            rig.safe_off()
        finally:
            rig.close()
            stack.close()


def _measure(rig: Rig, prompt: Callable[[str], None], wait: Callable[[str, str], Any]) -> Result:
    """Steps 1 to 4: the signs, the counts per revolution, the hanging zero."""
    wait("rest", "Let the pendulum hang at rest and keep the arm still, then press Enter")
    c0 = rig.counts()
    d_arm = _turn(
        rig, c0, 0, "arm", "counter-clockwise (seen from above)", prompt, wait, "arm_turn"
    )
    c0 = rig.counts()
    d_pend = _turn(
        rig, c0, 1, "pendulum", "clockwise (seen facing the arm's end)", prompt, wait,
        "pendulum_turn",
    )  # fmt: skip
    signs = [1 if d_arm > 0 else -1, 1 if d_pend > 0 else -1]
    rep = rig.reported_counts
    cpr = [
        taken_counts(name, d, rep[j] if rep else None)
        for j, (name, d) in enumerate((("arm", d_arm), ("pendulum", d_pend)))
    ]
    res = Result(
        encoder_signs=signs, counts_per_rev=cpr, counts_measured=[d_arm, d_pend], torque_sign=1
    )
    for j, name in enumerate(("arm", "pendulum")):
        if cpr[j] != abs(res.counts_measured[j]):
            res.notes.append(
                f"{name}: {abs(res.counts_measured[j])} counts measured, taken as {cpr[j]:g}"
                + (" (the board's own figure)" if rep else "")
            )
    wait("hanging", "Let the pendulum hang at rest again (arm still), then press Enter")
    c2 = rig.counts()
    off = signs[1] * 2 * math.pi * (c2[1] - c0[1]) / cpr[1]
    res.hanging_offset_rad = math.remainder(off, 2 * math.pi)  # whole turns are no offset
    if abs(res.hanging_offset_rad) > math.radians(5):
        raise CalibrationError(
            f"the pendulum rests {math.degrees(res.hanging_offset_rad):+.1f} deg from where "
            "it hung before: it was not at rest, or the encoder slips; repeat"
        )
    prompt(
        f"  pendulum at rest {math.degrees(res.hanging_offset_rad):+.2f} deg from where "
        "it hung before the turn (its zero is where it hangs when the backend opens)"
    )
    return res


def _pulse(
    rig: Rig,
    T: float,
    tau: float,
    cc: Calibrate,
    signs: List[int],
    cpr: List[float],
    sleep: Callable[[float], None],
) -> tuple:
    """A positive torque pulse of pulse_s, then observe_s at zero torque; the
    arm's move and its sign.  Cut to zero as soon as the arm moved
    max_travel_rad."""
    c0 = rig.counts()
    limit = cc.max_travel_rad
    moved = 0.0
    cut = False
    try:
        t0 = rig.clock()
        while True:
            el = rig.clock() - t0
            if el >= cc.pulse_s + cc.observe_s:
                break
            c = rig.drive(tau if el < cc.pulse_s else 0.0)
            moved = signs[0] * 2 * math.pi * (c[0] - c0[0]) / cpr[0]
            if abs(moved) > limit:
                cut = True
                break  # far enough: zero now
            if not rig.virtual:
                sleep(T)
    finally:
        rig.zero()
    if abs(moved) < 4 * 2 * math.pi / cpr[0]:
        raise CalibrationError(
            f"the arm moved {math.degrees(moved):+.2f} deg for the pulse: "
            "too little to tell the torque sign; is the amplifier enabled? "
            "(or raise --pulse-fraction)"
        )
    return (1 if moved > 0 else -1), moved, cut


def predicted_response(cfg: Config, tau: float, cc: Calibrate) -> float:
    """How far the config's model says the arm moves for the pulse (the sim
    backend, hanging pendulum, zero torque after pulse_s, observe_s more)."""
    import numpy as np

    changes: Dict[str, Any] = {f"plant.model.{k}": None for k in cfg.plant.model.to_dict()}
    changes["plant.counts_per_rev"] = 0
    changes.update(HANGING_AT_REST)
    p = config.replace(cfg, changes, "hw calibrate's prediction")
    T = p.loop.period_s
    be = SimBackend(plant.plant_params(p), T)
    n_on = max(1, int(math.ceil(cc.pulse_s / T - 1e-9)))
    n_all = n_on + int(round(cc.observe_s / T))
    q = []
    for k in range(n_all):
        be.write(tau if k < n_on else 0.0)
        q.append(be.read()[0][0])
    qa = np.asarray(q)
    limit = cc.max_travel_rad
    over = np.nonzero(np.abs(qa) > limit)[0]
    return float(abs(qa[over[0]] if len(over) else qa[-1]))


def snippet_of(res: Result, cfg: Config) -> str:
    """:func:`snippet` with what the backend unit of ``cfg`` adds to it
    (calport.Port.snippet_extra: the simulated board's start)."""
    port = backends.of(cfg).calibrate
    extra = port.snippet_extra(cfg, res.pendulum_at_start) if port is not None else []
    return snippet(res, extra)


def snippet(res: Result, extra: Sequence[str] = ()) -> str:
    """The measured values as a config snippet, then the ``extra`` lines."""
    signs = ", ".join(f"{v:d}" for v in res.encoder_signs)
    cpr = ", ".join(f"{v:g}" for v in res.counts_per_rev)
    lines = ["# measured by `furuta-rt hw calibrate`"]
    lines += [f"# {n}" for n in res.notes]
    lines += [
        "backend:",
        f"  {res.section}:",
        f"    encoder_signs: [{signs}]",
        f"    counts_per_rev: [{cpr}]   # measured {res.counts_measured[0]:+d}, "
        f"{res.counts_measured[1]:+d}",
        f"    pendulum_at_start: {res.pendulum_at_start}",
        f"    torque_sign: {res.torque_sign:d}",
    ]
    return "\n".join([*lines, *extra]) + "\n"
