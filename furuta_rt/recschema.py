"""The record schema: every ``fr_record`` field, every ``FR_RECF_*`` flag bit
and every ``FR_STATE_*`` loop state described once (name, unit, meaning).

``csrc/furuta.h`` declares the struct; this module says what its fields are.
Everything else is derived from here: the numpy dtype (:mod:`furuta_rt.core`
checks the field names and the bit values against the built C core at import),
the units in a run log's header (:mod:`furuta_rt.engine.logs`), the exports'
units (:mod:`furuta_rt.runtime.exports`) and the table in docs/design.md
("The record"; ``tests/core/test_recschema.py`` holds them equal).

Units are ASCII (``N*m``, ``rad/s^2``): they travel in CSV comment lines,
MATLAB structs and MCAP JSON schemas, whose readers do not all decode UTF-8.
A code's "unit" names its decoding, so that a column read alone says what its
numbers mean.

Pure data, no cffi: the layer below :mod:`furuta_rt.core`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Tuple

__all__ = [
    "RecField",
    "RecFlag",
    "LoopState",
    "FIELDS",
    "FLAGS",
    "STATES",
    "units",
    "record_bytes",
    "flag_text",
    "state_text",
    "doc_table",
]


@dataclass(frozen=True)
class RecField:
    name: str  #: the C member of fr_record (and the numpy field)
    dtype: str  #: numpy type code of the C member
    unit: str  #: SI unit (ASCII), or the decoding of a code
    meaning: str


@dataclass(frozen=True)
class RecFlag:
    name: str  #: FR_RECF_<NAME>
    bit: int
    meaning: str


@dataclass(frozen=True)
class LoopState:
    name: str  #: FR_STATE_<NAME>
    code: int
    meaning: str


#: the loop's per-tick states (docs/design.md, "State vocabulary")
STATES: Tuple[LoopState, ...] = (
    LoopState("IDLE", 0, "zero torque, control not applied"),
    LoopState("ENGAGED", 1, "the configured controller applies torque"),
    LoopState("TRIPPED", 2, "a hard limit or fault latched zero torque until re-armed"),
)

#: the record's flag bits, one per event or mode of the tick
FLAGS: Tuple[RecFlag, ...] = (
    RecFlag("CLAMPED", 1, "tau_cmd was clamped to tau_max"),
    RecFlag("PARAMS", 2, "a staged parameter set took effect at this tick"),
    RecFlag("ENGAGED", 4, "control engaged at this tick (t = 0)"),
    RecFlag("TRIPPED", 8, "this tick tripped (its zero torque is here)"),
    RecFlag("SWINGUP", 16, "the swing-up law ran this tick (the mode)"),
    RecFlag("CAUGHT", 32, "caught at this tick: swing-up -> the controller"),
    RecFlag("FELL", 64, "fell at this tick: the controller -> swing-up"),
    RecFlag("LETDOWN", 128, "the let-down law ran this tick"),
    RecFlag("RESTED", 256, "the let-down ended at this tick: zero torque, IDLE"),
    RecFlag(
        "OUTPUT_UNKNOWN",
        512,
        "the write and the safe-off both failed: what the output holds is unknown (tau is NaN)",
    ),
    RecFlag(
        "FALLBACK",
        1024,
        "the controller's solve ran out of its iteration budget: its fall-back law ran "
        "(the MPC: the LQR law)",
    ),
    RecFlag(
        "CATCHING",
        2048,
        "a catch request (arming.mode catch) waited this tick at zero torque for the "
        "window to hold",
    ),
    RecFlag(
        "CATCH_TIMEOUT",
        4096,
        "the catch request gave up at this tick (arming.timeout_s): zero torque, no request",
    ),
)


def state_text() -> str:
    """``code: 0 IDLE, 1 ENGAGED, 2 TRIPPED``."""
    return "code: " + ", ".join(f"{s.code} {s.name}" for s in STATES)


def flag_text() -> str:
    """``bits: 1 CLAMPED, 2 PARAMS, ...``."""
    return "bits: " + ", ".join(f"{f.bit} {f.name}" for f in FLAGS)


#: the record's fields, in the order of fr_record in csrc/furuta.h
FIELDS: Tuple[RecField, ...] = (
    RecField("tick", "u8", "period index", "the tick's index since the loop started"),
    RecField(
        "t", "f8", "s", "trajectory time: k T since control last engaged; 0 before it ever did"
    ),
    RecField("q1", "f8", "rad", "true arm position (simulation; NaN on hardware)"),
    RecField("q2", "f8", "rad", "true pendulum position, 0 upright (simulation; NaN on hardware)"),
    RecField("q1_m", "f8", "rad", "measured arm position"),
    RecField("q2_m", "f8", "rad", "measured pendulum position, wrapped into (-pi, pi]"),
    RecField("dq1_est", "f8", "rad/s", "estimated arm velocity"),
    RecField("dq2_est", "f8", "rad/s", "estimated pendulum velocity"),
    RecField("qd1", "f8", "rad", "the arm reference q_d1(t)"),
    RecField("dqd1", "f8", "rad/s", "its first derivative"),
    RecField("ddqd1", "f8", "rad/s^2", "its second derivative"),
    RecField("tau", "f8", "N*m", "torque written to the output"),
    RecField("tau_cmd", "f8", "N*m", "torque the controller asked for (before the clamp)"),
    RecField("y", "f8", "rad/s", "the output y of eq. (9) for tau_fl, NaN for other controllers"),
    RecField("wake_latency_ns", "i8", "ns", "actual wake minus deadline (0 unless real time)"),
    RecField("compute_ns", "i8", "ns", "time from the wake to the end of the tick"),
    RecField("state", "u4", state_text(), "the loop state (FR_STATE_*) at the end of the tick"),
    RecField("trip_cause", "u4", "code: FR_TRIP_*, 0 none", "the latched trip cause (FR_TRIP_*)"),
    RecField("flags", "u4", flag_text(), "the tick's events and modes (FR_RECF_*)"),
    RecField("overruns", "u4", "periods", "skipped periods, cumulative"),
    RecField(
        "solve_ns", "i8", "ns", "the controller's solve time this tick (the MPC's QP), 0 otherwise"
    ),
    RecField("solve_iters", "u4", "iterations", "the iterations of that solve, 0 otherwise"),
    RecField(
        "solve_fallbacks",
        "u4",
        "ticks",
        "ticks whose solve fell back (FR_RECF_FALLBACK), cumulative since the loop was made",
    ),
    RecField(
        "io_ns",
        "i8",
        "ns",
        "the backend's round trip for this tick's sample (the serial link: command sent to "
        "its answer received); 0 where the backend has none, -1 when the answer was missed",
    ),
)


def record_bytes() -> int:
    """sizeof(fr_record) as C lays the fields out: each aligned to its own
    size (all are 4 or 8 bytes), the whole to the largest."""
    off, most = 0, 1
    for f in FIELDS:
        size = int(f.dtype[1:])
        off = -(-off // size) * size + size
        most = max(most, size)
    return -(-off // most) * most


def units() -> Dict[str, str]:
    """field name -> unit, for every record field."""
    return {f.name: f.unit for f in FIELDS}


def doc_table() -> str:
    """The markdown tables of docs/design.md, "The record"."""
    out = ["| field | type | unit | meaning |", "|---|---|---|---|"]
    out += [f"| `{f.name}` | {f.dtype} | {f.unit} | {f.meaning} |" for f in FIELDS]
    out += ["", "| flag | bit | meaning |", "|---|---|---|"]
    out += [f"| `FR_RECF_{f.name}` | {f.bit} | {f.meaning} |" for f in FLAGS]
    out += ["", "| state | code | meaning |", "|---|---|---|"]
    out += [f"| `FR_STATE_{s.name}` | {s.code} | {s.meaning} |" for s in STATES]
    return "\n".join(out)
