"""The simulated Sensoray 626 board (``csrc/simboard/``) through ctypes.

The board is a shared library that exports the comedilib functions a backend
uses and behaves as the kernel's s626 driver does; its state (DAC output,
plant, counters, locks, faults) lives in a file that outlives the processes
using it.  This module creates such a board, reads it, advances it, breaks
it, and tells the backend where the library is::

    from furuta_rt.hw import simboard
    board = simboard.SimBoard.create("/dev/shm/furuta-simboard-comedi0",
                                     amp_gain_a_per_v=1.0, kt_nm_per_a=0.1,
                                     start="hanging")
    lib = simboard.library_path()        # for the s626 backend's config
    st = board.state()                   # st.ao_code, st.tau_nm, st.counter, st.x ...
    board.inject_counter_stuck(1)

The library is ``furuta_rt/_simboard*.so`` (built by ``pip install -e .``);
``$FURUTA_SIMBOARD_LIB`` overrides the path.  :class:`Comedi` is a minimal
comedilib binding over the same library (or the real ``libcomedi.so.0``),
for tests and tools.
"""

from __future__ import annotations

import ctypes
import errno as _errno
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Tuple, Union

__all__ = [
    "SimboardError",
    "library_path",
    "load",
    "state_path_for",
    "default_params",
    "SimBoard",
    "BoardState",
    "ComediInsn",
    "ComediInsnlist",
    "cr_pack",
    "INSN_READ",
    "INSN_WRITE",
    "INSN_BITS",
    "INSN_CONFIG",
    "INSN_GTOD",
    "SUBD_AI",
    "SUBD_AO",
    "SUBD_DIO",
    "SUBD_COUNTER",
    "AO_ZERO_CODE",
    "COUNTER_MASK",
]

PathLike = Union[str, "os.PathLike[str]"]

STATE_VERSION = 3
ENV_LIB = "FURUTA_SIMBOARD_LIB"
ENV_STATE = "FURUTA_SIMBOARD_STATE"
SHM_PREFIX = "/dev/shm/furuta-simboard-"

# comedi.h
INSN_READ = 0x4000000
INSN_WRITE = 0x8000001
INSN_BITS = 0xC000002
INSN_CONFIG = 0xC000003
INSN_GTOD = 0x6000004
SUBD_AI, SUBD_AO, SUBD_DIO, SUBD_COUNTER = 1, 2, 5, 6

#: the simulated board's own statement of the s626 DAC's 0 V code (simboard.h), kept
#: apart from the backend's FR_S626_DAC_ZERO so that each checks the other
AO_ZERO_CODE = 8191
COUNTER_MASK = 0xFFFFFF
N_AO, N_COUNTERS, N_SUBDEV, N_DIO_GROUPS = 4, 6, 6, 3

START = {"x0": 0, "upright": 0, "hanging": 1}

FAULT_CLEAR, FAULT_INSN_FAIL, FAULT_COUNTER_STUCK, FAULT_COUNTER_GLITCH, FAULT_VANISH = range(5)


class SimboardError(OSError):
    """A simboard_* call failed (errno in ``.errno``)."""


# ---- the C structs (csrc/simboard/simboard.h, csrc/furuta.h) ---------------------------
class _FrParams(ctypes.Structure):
    _fields_ = [("theta", ctypes.c_double * 9), ("beta", ctypes.c_double)]


class _FrPlantParams(ctypes.Structure):
    _fields_ = [
        ("model", _FrParams),
        ("substeps", ctypes.c_int),
        ("counts_per_rev", ctypes.c_int),
        ("tau_max_nm", ctypes.c_double),
        ("x0", ctypes.c_double * 4),
    ]


class SimboardParams(ctypes.Structure):
    _fields_ = [
        ("plant", _FrPlantParams),
        ("amp_gain_a_per_v", ctypes.c_double),
        ("kt_nm_per_a", ctypes.c_double),
        ("max_catchup_s", ctypes.c_double),
        ("ao_channel", ctypes.c_uint32),
        ("arm_counter", ctypes.c_uint32),
        ("pend_counter", ctypes.c_uint32),
        ("arm_sign", ctypes.c_int32),
        ("pend_sign", ctypes.c_int32),
        ("start", ctypes.c_int32),
        ("virtual_time", ctypes.c_int32),
        ("virtual_tick_us", ctypes.c_int32),
        ("enable_subdev", ctypes.c_int32),
        ("enable_channel", ctypes.c_uint32),
        ("enable_drop_s", ctypes.c_double),
    ]


class SimboardFault(ctypes.Structure):
    _fields_ = [
        ("kind", ctypes.c_int32),
        ("insn_index", ctypes.c_int32),
        ("every_list", ctypes.c_int32),
        ("err", ctypes.c_int32),
        ("channel", ctypes.c_int32),
        ("on", ctypes.c_int32),
        ("counts", ctypes.c_int32),
        ("sticky", ctypes.c_int32),
    ]


class SimboardState(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint32),
        ("virtual_time", ctypes.c_int32),
        ("sim_time_s", ctypes.c_double),
        ("x", ctypes.c_double * 4),
        ("ao_readback", ctypes.c_uint32 * N_AO),
        ("ao_written", ctypes.c_uint32 * N_AO),
        ("ao_code", ctypes.c_int32 * N_AO),
        ("ao_volts", ctypes.c_double * N_AO),
        ("volts", ctypes.c_double),
        ("tau_cmd_nm", ctypes.c_double),
        ("tau_nm", ctypes.c_double),
        ("counter", ctypes.c_uint32 * N_COUNTERS),
        ("lock_pid", ctypes.c_int32 * N_SUBDEV),
        ("dio_state", ctypes.c_uint32 * N_DIO_GROUPS),
        ("dio_io_bits", ctypes.c_uint32 * N_DIO_GROUPS),
        ("n_insnlists", ctypes.c_uint64),
        ("n_single_insns", ctypes.c_uint64),
        ("n_insns", ctypes.c_uint64),
        ("n_failed", ctypes.c_uint64),
        ("n_time_skips", ctypes.c_uint64),
        ("skipped_s", ctypes.c_double),
        ("fail_insn_index", ctypes.c_int32),
        ("fail_every_list", ctypes.c_int32),
        ("fail_err", ctypes.c_int32),
        ("stuck_mask", ctypes.c_uint32),
        ("glitch_counts", ctypes.c_int32 * N_COUNTERS),
        ("vanished", ctypes.c_int32),
        ("amp_enabled", ctypes.c_int32),
        ("hold_mask", ctypes.c_uint32),
        ("hold_q", ctypes.c_double * 2),
        ("push_tau", ctypes.c_double * 2),
        ("push_left_s", ctypes.c_double),
        ("params", SimboardParams),
    ]


class ComediInsn(ctypes.Structure):
    """comedi.h's ``comedi_insn`` (40 bytes on LP64)."""

    _fields_ = [
        ("insn", ctypes.c_uint),
        ("n", ctypes.c_uint),
        ("data", ctypes.POINTER(ctypes.c_uint)),
        ("subdev", ctypes.c_uint),
        ("chanspec", ctypes.c_uint),
        ("unused", ctypes.c_uint * 3),
    ]


class ComediInsnlist(ctypes.Structure):
    _fields_ = [("n_insns", ctypes.c_uint), ("insns", ctypes.POINTER(ComediInsn))]


class ComediRange(ctypes.Structure):
    _fields_ = [("min", ctypes.c_double), ("max", ctypes.c_double), ("unit", ctypes.c_uint)]


def cr_pack(chan: int, rng: int = 0, aref: int = 0) -> int:
    return ((aref & 0x3) << 24) | ((rng & 0xFF) << 16) | chan


# ---- finding and loading the library -------------------------------------------------
def library_path() -> Path:
    """The simulated board's shared library: ``$FURUTA_SIMBOARD_LIB``, else
    ``_simboard*.so`` in the package directory.  Give it to the s626 backend in
    place of ``libcomedi.so.0``."""
    env = os.environ.get(ENV_LIB)
    if env:
        p = Path(env)
        if not p.is_file():
            raise FileNotFoundError(f"{ENV_LIB}={env}: no such file")
        return p
    here = Path(__file__).resolve().parent.parent  # the package: furuta_rt/_simboard*.so
    found = sorted(here.glob("_simboard*.so"))
    if not found:
        raise FileNotFoundError(
            f"the simulated board library (_simboard*.so) is not built in {here}: "
            f"run `pip install -e .` in the repository, or set {ENV_LIB}"
        )
    return found[0]


_loaded: dict = {}


def load(path: Optional[PathLike] = None) -> ctypes.CDLL:
    """The library with the simboard_* prototypes set (cached per path); checks
    that its struct sizes match this module's."""
    p = str(Path(path) if path is not None else library_path())
    lib = _loaded.get(p)
    if lib is not None:
        return lib
    lib = ctypes.CDLL(p, use_errno=True)
    c_char_p, c_int, c_double = ctypes.c_char_p, ctypes.c_int, ctypes.c_double
    sizes = (ctypes.c_uint64 * 4)()
    lib.simboard_abi.argtypes = [ctypes.POINTER(ctypes.c_uint64)]
    lib.simboard_abi.restype = ctypes.c_uint32
    version = lib.simboard_abi(sizes)
    want = (
        ctypes.sizeof(SimboardParams),
        ctypes.sizeof(SimboardState),
        ctypes.sizeof(SimboardFault),
        ctypes.sizeof(_FrPlantParams),
    )
    if version != STATE_VERSION or tuple(sizes) != want:
        raise ImportError(
            f"{p} is simboard version {version} with struct sizes {tuple(sizes)}; this "
            f"module expects version {STATE_VERSION} with {want}: rebuild it with "
            f"`pip install -e .`"
        )
    lib.simboard_default_params.argtypes = [ctypes.POINTER(SimboardParams)]
    lib.simboard_default_params.restype = None
    lib.simboard_init.argtypes = [c_char_p, ctypes.POINTER(SimboardParams)]
    lib.simboard_advance.argtypes = [c_char_p, c_double]
    lib.simboard_read_state.argtypes = [c_char_p, ctypes.POINTER(SimboardState)]
    lib.simboard_inject.argtypes = [c_char_p, ctypes.POINTER(SimboardFault)]
    lib.simboard_set_plant_state.argtypes = [c_char_p, ctypes.POINTER(c_double)]
    lib.simboard_set_virtual_time.argtypes = [c_char_p, c_int]
    lib.simboard_push.argtypes = [c_char_p, c_double, c_double, c_double]
    lib.simboard_hold.argtypes = [c_char_p, ctypes.c_uint32, ctypes.POINTER(c_double)]
    lib.simboard_state_path.argtypes = [c_char_p, ctypes.c_char_p, ctypes.c_size_t]
    for name in (
        "simboard_init",
        "simboard_advance",
        "simboard_read_state",
        "simboard_inject",
        "simboard_set_plant_state",
        "simboard_set_virtual_time",
        "simboard_state_path",
        "simboard_push",
        "simboard_hold",
    ):
        getattr(lib, name).restype = c_int
    _loaded[p] = lib
    return lib


def _check(rc: int, what: str) -> None:
    if rc != 0:
        e = ctypes.get_errno()
        raise SimboardError(e, f"{what}: {os.strerror(e)}")


def _b(path: PathLike) -> bytes:
    return os.fsencode(os.fspath(path))


def state_path_for(device: str = "/dev/comedi0") -> str:
    """The state file comedi_open(device) uses: ``$FURUTA_SIMBOARD_STATE``, else
    ``/dev/shm/furuta-simboard-<basename(device)>``."""
    env = os.environ.get(ENV_STATE)
    if env:
        return env
    return SHM_PREFIX + os.path.basename(device)


def default_params(lib_path: Optional[PathLike] = None) -> SimboardParams:
    """The C defaults: Table I, beta 100, 10 substeps/ms, 1000 counts/rev, 10 N*m,
    AO 0, counters 0A/1A, gain and Kt NaN (they must be set)."""
    p = SimboardParams()
    load(lib_path).simboard_default_params(ctypes.byref(p))
    return p


# ---- the board -------------------------------------------------------------------------
@dataclass(frozen=True)
class BoardState:
    """A copy of the board (simboard_state)."""

    sim_time_s: float
    x: Tuple[float, float, float, float]
    ao_readback: Tuple[int, ...]
    ao_written: Tuple[bool, ...]
    ao_code: Tuple[int, ...]
    ao_volts: Tuple[float, ...]
    volts: float
    tau_cmd_nm: float
    tau_nm: float
    counter: Tuple[int, ...]
    lock_pid: Tuple[int, ...]
    dio_state: Tuple[int, ...]
    dio_io_bits: Tuple[int, ...]
    n_insnlists: int
    n_single_insns: int
    n_insns: int
    n_failed: int
    n_time_skips: int
    skipped_s: float
    fail_insn_index: int
    fail_every_list: bool
    fail_err: int
    stuck_mask: int
    glitch_counts: Tuple[int, ...]
    vanished: bool
    amp_enabled: bool  # False: the enable input's pump stopped, the torque is 0
    virtual_time: bool
    ao_channel: int
    arm_counter: int
    pend_counter: int
    counts_per_rev: int
    hold_mask: int = 0  # bit j: joint j held by the hand (simboard_hold)
    hold_q: Tuple[float, float] = (0.0, 0.0)
    push_tau: Tuple[float, float] = (0.0, 0.0)  # the push in force, N·m
    push_left_s: float = 0.0

    def signed_count(self, channel: int, preload: int = 0x800000) -> int:
        """counter[channel] - preload, wrapped to [-2^23, 2^23)."""
        return ((self.counter[channel] - preload + 0x800000) & COUNTER_MASK) - 0x800000


class SimBoard:
    """One simulated board, named by its state file."""

    def __init__(self, state_path: PathLike, lib_path: Optional[PathLike] = None) -> None:
        self.path = os.fspath(state_path)
        self.lib = load(lib_path)

    @classmethod
    def create(
        cls,
        state_path: PathLike,
        *,
        amp_gain_a_per_v: float,
        kt_nm_per_a: float,
        theta: Optional[Sequence[float]] = None,
        beta: Optional[float] = None,
        substeps: Optional[int] = None,
        counts_per_rev: Optional[int] = None,
        tau_max_nm: Optional[float] = None,
        x0: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
        start: str = "upright",
        ao_channel: int = 0,
        arm_counter: int = 0,
        pend_counter: int = 1,
        arm_sign: int = 1,
        pend_sign: int = 1,
        virtual_time: bool = False,
        max_catchup_s: float = 10.0,
        tick_s: Optional[float] = None,
        enable: Optional[Tuple[int, int]] = None,
        enable_drop_s: float = 0.02,
        lib_path: Optional[PathLike] = None,
    ) -> SimBoard:
        """simboard_init: a freshly attached board (DAC at 0 V, readback 0,
        counters 0).  Unset plant values take the C defaults (Table I, beta 100,
        10 substeps, 1000 counts/rev, 10 N*m).  ``start``: "upright" (x0 as given,
        q2 = 0 is up) or "hanging" (q1 = x0[0], q2 = pi, at rest).  ``tick_s``:
        the "ticks" clock (virtual_time 2): every insnlist that reads a counter
        first advances the plant by tick_s.  ``enable``: (DIO subdevice,
        channel) of the amplifier's enable input, fed by a charge pump: the
        motor gets torque only within ``enable_drop_s`` (plant time) of the
        last edge there; None: always enabled."""
        if start not in START:
            raise ValueError(f"start: got {start!r}; allowed: upright, hanging")
        p = default_params(lib_path)
        if theta is not None:
            if len(theta) != 9:
                raise ValueError("theta: need 9 values (theta1..theta9)")
            p.plant.model.theta[:] = [float(v) for v in theta]
        if beta is not None:
            p.plant.model.beta = float(beta)
        if substeps is not None:
            p.plant.substeps = int(substeps)
        if counts_per_rev is not None:
            p.plant.counts_per_rev = int(counts_per_rev)
        if tau_max_nm is not None:
            p.plant.tau_max_nm = float(tau_max_nm)
        if len(x0) != 4:
            raise ValueError("x0: need [q1, q2, dq1, dq2]")
        p.plant.x0[:] = [float(v) for v in x0]
        p.amp_gain_a_per_v = float(amp_gain_a_per_v)
        p.kt_nm_per_a = float(kt_nm_per_a)
        p.max_catchup_s = float(max_catchup_s)
        p.ao_channel, p.arm_counter, p.pend_counter = ao_channel, arm_counter, pend_counter
        p.arm_sign, p.pend_sign = arm_sign, pend_sign
        p.start = START[start]
        p.virtual_time = 1 if virtual_time else 0
        if tick_s is not None:
            p.virtual_time = 2
            p.virtual_tick_us = int(round(tick_s * 1e6))
        if enable is not None:
            p.enable_subdev, p.enable_channel = int(enable[0]), int(enable[1])
            p.enable_drop_s = float(enable_drop_s)
        return cls.create_from_params(state_path, p, lib_path=lib_path)

    @classmethod
    def create_from_params(
        cls, state_path: PathLike, params: SimboardParams, lib_path: Optional[PathLike] = None
    ) -> SimBoard:
        board = cls(state_path, lib_path)
        _check(
            board.lib.simboard_init(_b(board.path), ctypes.byref(params)),
            f"simboard_init({board.path})",
        )
        return board

    def state(self) -> BoardState:
        """simboard_read_state (catches the plant up to now unless virtual time)."""
        s = SimboardState()
        _check(
            self.lib.simboard_read_state(_b(self.path), ctypes.byref(s)),
            f"simboard_read_state({self.path})",
        )
        return BoardState(
            sim_time_s=s.sim_time_s,
            x=tuple(s.x),
            ao_readback=tuple(s.ao_readback),
            ao_written=tuple(bool(v) for v in s.ao_written),
            ao_code=tuple(s.ao_code),
            ao_volts=tuple(s.ao_volts),
            volts=s.volts,
            tau_cmd_nm=s.tau_cmd_nm,
            tau_nm=s.tau_nm,
            counter=tuple(s.counter),
            lock_pid=tuple(s.lock_pid),
            dio_state=tuple(s.dio_state),
            dio_io_bits=tuple(s.dio_io_bits),
            n_insnlists=s.n_insnlists,
            n_single_insns=s.n_single_insns,
            n_insns=s.n_insns,
            n_failed=s.n_failed,
            n_time_skips=s.n_time_skips,
            skipped_s=s.skipped_s,
            fail_insn_index=s.fail_insn_index,
            fail_every_list=bool(s.fail_every_list),
            fail_err=s.fail_err,
            stuck_mask=s.stuck_mask,
            glitch_counts=tuple(s.glitch_counts),
            vanished=bool(s.vanished),
            amp_enabled=bool(s.amp_enabled),
            virtual_time=bool(s.virtual_time),
            ao_channel=s.params.ao_channel,
            arm_counter=s.params.arm_counter,
            pend_counter=s.params.pend_counter,
            counts_per_rev=s.params.plant.counts_per_rev,
            hold_mask=s.hold_mask,
            hold_q=(s.hold_q[0], s.hold_q[1]),
            push_tau=(s.push_tau[0], s.push_tau[1]),
            push_left_s=s.push_left_s,
        )

    def advance(self, seconds: float) -> None:
        """simboard_advance: integrate `seconds` more of simulated time now."""
        _check(
            self.lib.simboard_advance(_b(self.path), float(seconds)),
            f"simboard_advance({self.path}, {seconds})",
        )

    def set_plant_state(self, x: Sequence[float]) -> None:
        arr = (ctypes.c_double * 4)(*[float(v) for v in x])
        _check(
            self.lib.simboard_set_plant_state(_b(self.path), arr),
            f"simboard_set_plant_state({self.path})",
        )

    def push(self, tau_arm_nm: float, tau_pend_nm: float, seconds: float) -> None:
        """simboard_push: an external torque on each joint for ``seconds``
        of plant time (|tau| <= 10 N·m, 0 < seconds <= 10)."""
        _check(
            self.lib.simboard_push(
                _b(self.path), float(tau_arm_nm), float(tau_pend_nm), float(seconds)
            ),
            f"simboard_push({self.path}, {tau_arm_nm}, {tau_pend_nm}, {seconds})",
        )

    def hold(self, q1: Optional[float] = None, q2: Optional[float] = None) -> None:
        """simboard_hold: hold the arm at q1 and/or the pendulum at q2 (rad),
        at rest, until :meth:`release` (None: that joint is free)."""
        mask = (0 if q1 is None else 1) | (0 if q2 is None else 2)
        arr = (ctypes.c_double * 2)(0.0 if q1 is None else q1, 0.0 if q2 is None else q2)
        _check(self.lib.simboard_hold(_b(self.path), mask, arr), f"simboard_hold({self.path})")

    def release(self) -> None:
        """Let go of both joints."""
        arr = (ctypes.c_double * 2)(0.0, 0.0)
        _check(self.lib.simboard_hold(_b(self.path), 0, arr), f"simboard_release({self.path})")

    def set_virtual_time(self, on: bool) -> None:
        _check(
            self.lib.simboard_set_virtual_time(_b(self.path), 1 if on else 0),
            f"simboard_set_virtual_time({self.path})",
        )

    # -- faults ------------------------------------------------------------------------
    def _inject(self, **fields: int) -> None:
        f = SimboardFault(**fields)
        _check(
            self.lib.simboard_inject(_b(self.path), ctypes.byref(f)),
            f"simboard_inject({self.path}, {fields})",
        )

    def clear_faults(self) -> None:
        self._inject(kind=FAULT_CLEAR)

    def inject_insn_fail(
        self, insn_index: int = 0, every_list: bool = False, err: int = _errno.EIO
    ) -> None:
        """Instruction `insn_index` (0-based) of the next list that long fails
        with `err` (every list if `every_list`)."""
        self._inject(
            kind=FAULT_INSN_FAIL, insn_index=insn_index, every_list=1 if every_list else 0, err=err
        )

    def inject_counter_stuck(self, channel: int, on: bool = True) -> None:
        self._inject(kind=FAULT_COUNTER_STUCK, channel=channel, on=1 if on else 0)

    def inject_counter_glitch(self, channel: int, counts: int, sticky: bool = False) -> None:
        self._inject(
            kind=FAULT_COUNTER_GLITCH, channel=channel, counts=counts, sticky=1 if sticky else 0
        )

    def inject_vanish(self, on: bool = True) -> None:
        self._inject(kind=FAULT_VANISH, on=1 if on else 0)
