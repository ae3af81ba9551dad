"""The guided calibration of a Sensoray 626 rig (``furuta-rt hw calibrate``).

Steps, each announced through ``prompt`` and waited for through ``wait``
(both injectable, so a test drives them on the simulated board):

1. rest: the pendulum hangs at rest, the arm still; both counters read.
2. arm_turn: the user turns the arm one full revolution counter-clockwise
   (seen from above, Fig. 1) back to its mark: the count difference gives
   the arm's counts per revolution and its sign (q1 grows counter-clockwise).
3. pendulum_turn: the same for the pendulum, one revolution clockwise (seen
   facing the arm's end, Fig. 1: q2 grows clockwise).
4. hanging: the pendulum hangs at rest again: its zero (q2 = pi there,
   ``pendulum_at_start: hanging``) and how far the rest moved.
5. pulse: with the arm free, a torque pulse of calibrate.pulse_fraction x
   backend.s626.tau_max_nm for calibrate.pulse_s; the arm's answer gives the
   torque sign (and how far it moved against the config's model's
   prediction: a rough check of the amplifier gain x Kt).  Zero torque is
   written after the pulse, on every error and at the end.

The backend is opened with encoder signs and torque sign +1 (the measured
signs are absolute), so nothing here needs the values it measures.
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional

from furuta_rt import safestop
from furuta_rt.hw import backends, plant, s626, simboard
from furuta_rt.hw.sim import SimBackend

Config = Dict[str, Any]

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


class CalibrationError(Exception):
    """The procedure cannot go on; zero torque has been written."""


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


def nominal_counts(measured: int) -> float:
    """The common encoder resolution within 2 % of a hand-turned count, else
    the count itself (a turn by hand ends a few counts off its mark)."""
    m = abs(measured)
    best = min(COMMON_COUNTS, key=lambda c: abs(c - m))
    return float(best if abs(best - m) <= 0.02 * best else m)


def provisional(cfg: Config) -> Config:
    """cfg with signs +1 and placeholders for what calibration measures."""
    out = copy.deepcopy(cfg)
    s = out["backend"]["s626"]
    s["encoder_signs"] = [1, 1]
    s["torque_sign"] = 1
    if s["counts_per_rev"] is None:
        s["counts_per_rev"] = [1000.0, 1000.0]
    s["pendulum_at_start"] = "hanging"
    out["backend"]["simulated"]["start"] = "hanging"
    return out


def _turn(
    be: Any,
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
    be.read_positions()
    c1, _ = be.counts()
    d = int(c1[joint] - c0[joint])
    other = int(c1[1 - joint] - c0[1 - joint])
    prompt(
        f"  {name}: {d:+d} counts for one revolution {direction}"
        + (f" (the other joint moved {other:+d} counts)" if other else "")
    )
    if abs(d) < 16:
        raise CalibrationError(
            f"the {name} encoder counted {d:+d} for a full turn: check its "
            f"cable and backend.s626.encoder_channels"
        )
    return d


def run(
    cfg: Config,
    prompt: Callable[[str], None],
    wait: Callable[[str, str], Any],
    pulse_fraction: Optional[float] = None,
    sleep: Callable[[float], None] = time.sleep,
) -> Result:
    """The whole procedure; always ends with zero torque."""
    s = cfg["backend"]["s626"]
    for key in ("amp_gain_a_per_v", "motor_kt_nm_per_a", "tau_max_nm"):
        if s[key] is None:
            raise CalibrationError(
                f"backend.s626.{key} is not set: take it from the data sheet "
                f"({s626.REQUIRED[key]}); the torque pulse needs it"
            )
    cc = cfg["calibrate"]
    frac = cc["pulse_fraction"] if pulse_fraction is None else pulse_fraction
    if not 0 < frac <= 0.5:
        raise CalibrationError(
            f"pulse fraction {frac:g}: allowed 0 < fraction <= 0.5 of backend.s626.tau_max_nm"
        )
    pcfg = provisional(cfg)
    virtual = backends.virtual_time_ok(pcfg)
    # every terminating signal: zero torque at once, then StopSignal (docs/safety.md)
    stack = contextlib.ExitStack()
    guard = stack.enter_context(safestop.torque_guard())
    try:
        be = s626.open_backend(pcfg, reset_simulated=pcfg["backend"]["simulated"]["reset"])
    except BaseException:
        stack.close()
        raise
    guard.zero = be.safe_off
    try:
        be.safe_off()
        prompt("furuta-rt hw calibrate: zero torque written (DAC code 8191).")
        wait("rest", "Let the pendulum hang at rest and keep the arm still, then press Enter")
        be.read_positions()
        c0, _ = be.counts()
        d_arm = _turn(
            be, c0, 0, "arm", "counter-clockwise (seen from above)", prompt, wait, "arm_turn"
        )
        be.read_positions()
        c0, _ = be.counts()
        d_pend = _turn(
            be,
            c0,
            1,
            "pendulum",
            "clockwise (seen facing the arm's end)",
            prompt,
            wait,
            "pendulum_turn",
        )
        signs = [1 if d_arm > 0 else -1, 1 if d_pend > 0 else -1]
        cpr = [nominal_counts(d_arm), nominal_counts(d_pend)]
        res = Result(
            encoder_signs=signs, counts_per_rev=cpr, counts_measured=[d_arm, d_pend], torque_sign=1
        )
        for j, name in enumerate(("arm", "pendulum")):
            if cpr[j] != abs(res.counts_measured[j]):
                res.notes.append(
                    f"{name}: {abs(res.counts_measured[j])} counts measured, taken as {cpr[j]:g}"
                )
        wait("hanging", "Let the pendulum hang at rest again (arm still), then press Enter")
        be.read_positions()
        c2, _ = be.counts()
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
        tau = frac * s["tau_max_nm"]
        wait(
            "pulse",
            f"The arm must be free to turn. Press Enter to apply {tau:.3g} N·m "
            f"for {cc['pulse_s']:g} s",
        )
        res.torque_sign, res.arm_response_rad, cut = _pulse(
            be, pcfg, tau, cc, signs, cpr, virtual, sleep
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
        return res
    finally:
        be.safe_off()
        stack.close()


def _clock(pcfg: Config) -> Callable[[], float]:
    """The rig's time: the simulated board's own clock (it may run on the
    loop's reads, not the wall clock), else CLOCK_MONOTONIC."""
    if pcfg["backend"]["s626"]["library"] == "simulated":
        board = simboard.SimBoard(simboard.state_path_for(pcfg["backend"]["s626"]["device"]))
        return lambda: board.state().sim_time_s
    return time.monotonic


def _pulse(
    be: Any,
    pcfg: Config,
    tau: float,
    cc: Dict[str, Any],
    signs: List[int],
    cpr: List[float],
    virtual: bool,
    sleep: Callable[[float], None],
) -> tuple:
    """A positive torque pulse of pulse_s, then observe_s at zero torque; the
    arm's move and its sign.  Cut to zero as soon as the arm moved
    max_travel_rad."""
    T = pcfg["loop"]["period_s"]
    clock = _clock(pcfg)
    be.read_positions()
    c0, _ = be.counts()
    limit = cc["max_travel_rad"]
    moved = 0.0
    cut = False
    try:
        t0 = clock()
        while True:
            el = clock() - t0
            if el >= cc["pulse_s"] + cc["observe_s"]:
                break
            be.write(tau if el < cc["pulse_s"] else 0.0)
            be.read_positions()
            c, _ = be.counts()
            moved = signs[0] * 2 * math.pi * (c[0] - c0[0]) / cpr[0]
            if abs(moved) > limit:
                cut = True
                break  # far enough: zero now
            if not virtual:
                sleep(T)
    finally:
        be.safe_off()
    if abs(moved) < 4 * 2 * math.pi / cpr[0]:
        raise CalibrationError(
            f"the arm moved {math.degrees(moved):+.2f} deg for the pulse: "
            "too little to tell the torque sign; is the amplifier enabled? "
            "(or raise --pulse-fraction)"
        )
    return (1 if moved > 0 else -1), moved, cut


def predicted_response(cfg: Config, tau: float, cc: Dict[str, Any]) -> float:
    """How far the config's model says the arm moves for the pulse (the sim
    backend, hanging pendulum, zero torque after pulse_s, observe_s more)."""
    import numpy as np

    p = copy.deepcopy(cfg)
    p["plant"]["model"] = {k: None for k in p["plant"]["model"]}
    p["plant"]["counts_per_rev"] = 0
    p["plant"]["initial_state"].update(q1_rad=0.0, q2_rad=math.pi, dq1_rad_s=0.0, dq2_rad_s=0.0)
    T = p["loop"]["period_s"]
    be = SimBackend(plant.plant_params(p), T)
    n_on = max(1, int(math.ceil(cc["pulse_s"] / T - 1e-9)))
    n_all = n_on + int(round(cc["observe_s"] / T))
    q = []
    for k in range(n_all):
        be.write(tau if k < n_on else 0.0)
        q.append(be.read()[0][0])
    qa = np.asarray(q)
    limit = cc["max_travel_rad"]
    over = np.nonzero(np.abs(qa) > limit)[0]
    return float(abs(qa[over[0]] if len(over) else qa[-1]))


def snippet(res: Result) -> str:
    """The measured values as a config snippet."""
    signs = ", ".join(f"{v:d}" for v in res.encoder_signs)
    cpr = ", ".join(f"{v:g}" for v in res.counts_per_rev)
    lines = ["# measured by `furuta-rt hw calibrate`"]
    lines += [f"# {n}" for n in res.notes]
    lines += [
        "backend:",
        "  s626:",
        f"    encoder_signs: [{signs}]",
        f"    counts_per_rev: [{cpr}]   # measured {res.counts_measured[0]:+d}, "
        f"{res.counts_measured[1]:+d}",
        f"    pendulum_at_start: {res.pendulum_at_start}",
        f"    torque_sign: {res.torque_sign:d}",
    ]
    return "\n".join(lines) + "\n"
