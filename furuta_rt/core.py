"""Thin wrappers over the C core (``csrc/furuta.h``).

Each wrapper owns its C memory (``ffi.new`` / ``ffi.gc``) and turns the
core's return codes into exceptions that say what to do.  Nothing here
knows about YAML or the command line; :mod:`furuta_rt.config` builds the
parameter structs through the ``*_struct`` helpers below.
"""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path
from typing import Any, Dict, Optional, Sequence

import numpy as np

from furuta_rt import _srchash, recschema
from furuta_rt._core import ffi, lib

_srchash.check_fresh(ffi, lib, Path(__file__).resolve().parent)  # no stale C core

__all__ = [
    "ffi",
    "lib",
    "CoreError",
    "RECORD_DTYPE",
    "Loop",
    "Ring",
    "trip_name",
]


#: what a user outside systemd does about a refused SCHED_FIFO or mlockall
#: (the C core's message names systemd's LimitRTPRIO= and the capabilities)
RT_LIMITS_HINT = (
    "Outside systemd, as a user: raise the limits in the shell (`ulimit -r 99; "
    "ulimit -l unlimited`, up to the hard limits) or for good in "
    "/etc/security/limits.conf (`USER - rtprio 99` and `USER - memlock "
    "unlimited`, then log in again)."
)


class CoreError(RuntimeError):
    """A call into the C core failed."""

    def __init__(self, what: str, code: int, hint: str = "") -> None:
        self.code = code
        names = {
            lib.FR_EINVAL: "invalid parameter",
            lib.FR_ENOMEM: "out of memory",
            lib.FR_ESTATE: "not allowed in this state",
            lib.FR_EIO: "I/O error",
            lib.FR_EPERM: "permission denied",
            lib.FR_ESYS: "system error",
            lib.FR_EAGAIN: "nothing new yet",
        }
        msg = f"{what}: {names.get(code, f'error {code}')}"
        if code == lib.FR_ESYS:
            e = ffi.errno
            msg += f" ({os.strerror(e)})" if e else ""
        if hint:
            msg += f". {hint}"
        super().__init__(msg)


def check(rc: int, what: str, hint: str = "") -> int:
    if rc < 0:
        raise CoreError(what, rc, hint)
    return rc


def _record_dtype() -> np.dtype:
    """The numpy dtype of ``fr_record``: types from :mod:`furuta_rt.recschema`,
    laid out from cffi's offsets."""
    fields = {f.name: f.dtype for f in recschema.FIELDS}
    ctype = ffi.typeof("fr_record")
    declared = [name for name, _ in ctype.fields]
    flags = {n[len("FR_RECF_") :]: getattr(lib, n) for n in dir(lib) if n.startswith("FR_RECF_")}
    states = {n[len("FR_STATE_") :]: getattr(lib, n) for n in dir(lib) if n.startswith("FR_STATE_")}
    if (
        declared != list(fields)
        or flags != {f.name: f.bit for f in recschema.FLAGS}
        or states != {s.name: s.code for s in recschema.STATES}
    ):
        raise _srchash.StaleBuildError(
            "furuta_rt: fr_record, FR_RECF_* or FR_STATE_* in csrc/furuta.h and "
            "furuta_rt/recschema.py disagree; rebuild with `pip install -e .`"
        )
    return np.dtype(
        {
            "names": declared,
            "formats": [fields[n] for n in declared],
            "offsets": [ffi.offsetof("fr_record", n) for n in declared],
            "itemsize": ffi.sizeof("fr_record"),
        }
    )


RECORD_DTYPE: np.dtype = _record_dtype()

#: the loop's per-tick state (docs/design.md, "State vocabulary"), from
#: :data:`furuta_rt.recschema.STATES`
STATE_NAMES = {s.code: s.name for s in recschema.STATES}


def trip_name(cause: int) -> str:
    return ffi.string(lib.fr_trip_name(cause)).decode()


def records(n: int) -> np.ndarray:
    """A zeroed record buffer that C can write into."""
    return np.zeros(n, dtype=RECORD_DTYPE)


def _rec_ptr(buf: Optional[np.ndarray]) -> Any:
    if buf is None:
        return ffi.NULL
    if buf.dtype != RECORD_DTYPE or not buf.flags.c_contiguous:
        raise ValueError("record buffer must be a contiguous RECORD_DTYPE array")
    return ffi.cast("fr_record *", ffi.from_buffer(buf, require_writable=True))


# ---- parameter structs ---------------------------------------------------


def params_struct(theta: Sequence[float], beta: float) -> Any:
    p = ffi.new("fr_params *")
    if len(theta) != 9:
        raise ValueError("theta needs 9 values (theta1..theta9)")
    p.theta = list(map(float, theta))
    p.beta = float(beta)
    return p


def ctrl_in_struct(
    q: Sequence[float], dq: Sequence[float], qd1: float, dqd1: float, ddqd1: float
) -> Any:
    c = ffi.new("fr_ctrl_in *")
    c.q = list(map(float, q))
    c.dq = list(map(float, dq))
    c.qd1, c.dqd1, c.ddqd1 = float(qd1), float(dqd1), float(ddqd1)
    return c


# ---- backends --------------------------------------------------------------


class Backend:
    """Base of the backend wrappers: owns a ``fr_backend *``."""

    _ptr: Any

    @property
    def ptr(self) -> Any:
        return self._ptr

    def safe_off(self) -> None:
        check(lib.fr_backend_safe_off(self._ptr), "safe-off")

    @property
    def last_tau(self) -> float:
        return float(lib.fr_backend_last_tau(self._ptr))

    @property
    def timed_io(self) -> bool:
        """The loop times its read + write (its C ops' FR_BK_TIMED_IO)."""
        return bool(lib.fr_backend_timed_io(self._ptr))

    def read(self) -> tuple:
        """One reading outside a loop: (measured [q1, q2], true or NaN)."""
        q, qt = ffi.new("double[2]"), ffi.new("double[2]")
        check(lib.fr_backend_read(self._ptr, q, qt), "backend read", "the backend reported a fault")
        return [q[0], q[1]], [qt[0], qt[1]]

    def write(self, tau_nm: float) -> None:
        """One torque write outside a loop (tools and tests)."""
        check(
            lib.fr_backend_write(self._ptr, float(tau_nm)),
            "backend write",
            "the backend reported a fault",
        )

    def trip_detail(self) -> str:
        """What a "backend" trip was, named by the backend (e.g. the serial
        link's "link_crc"); '' when it has nothing more to say."""
        return ""

    def report(self) -> Dict[str, Any]:
        """What the backend reports of itself for a run's summary, under its
        own keys (the serial link: ``link``, its round trips and missed
        frames); empty when it has nothing to add."""
        return {}


# ---- the loop ----------------------------------------------------------------


def _free_loop(ptr: Any) -> None:
    if lib.fr_rt_alive(ptr):
        lib.fr_rt_stop(ptr)
    lib.fr_loop_free(ptr)


class Loop:
    """The C loop over one backend: the tick and its three clocks."""

    def __init__(self, loop_params: Any, safety: Any, backend: Backend) -> None:
        out = ffi.new("fr_loop **")
        check(
            lib.fr_loop_new(loop_params, safety, backend.ptr, out),
            "create loop",
            "the configuration was not validated; run `furuta-rt check`",
        )
        # the destructor holds the backend: it is closed only after the loop
        # (whose stop runs a last zero-torque tick on it) is gone
        self._ptr = ffi.gc(out[0], lambda p, _b=backend: _free_loop(p))
        self.backend = backend
        self.period_s = float(loop_params.period_s)
        self.ring: Optional[Ring] = None
        self.rt_info: Optional[dict] = None

    # requests, taken at the next tick boundary
    def arm(self) -> None:
        lib.fr_loop_arm(self._ptr)

    def disarm(self) -> None:
        lib.fr_loop_disarm(self._ptr)

    def trip(self) -> None:
        lib.fr_loop_trip(self._ptr)

    def let_down(self) -> None:
        """With swing_up.let_down: let the pendulum down, then DISARMED."""
        lib.fr_loop_let_down(self._ptr)

    def arm_on_catch(self) -> None:
        """Engage in the tick the catch window (loop params' arming) has held."""
        lib.fr_loop_arm_on_catch(self._ptr)

    def heartbeat(self) -> None:
        lib.fr_loop_heartbeat(self._ptr)

    def stage(self, loop_params: Any = None, safety: Any = None) -> None:
        """Stage loop parameters and/or safety limits, taken as one set at the
        next tick boundary (that tick's record has FR_RECF_PARAMS)."""
        rc = lib.fr_loop_stage(
            self._ptr,
            loop_params if loop_params is not None else ffi.NULL,
            safety if safety is not None else ffi.NULL,
        )
        if rc == lib.FR_ESTATE:
            raise CoreError(
                "stage parameters", rc, "the previous set is still pending; wait one tick and retry"
            )
        check(rc, "stage parameters", "a value is out of range or the period changed")

    @property
    def pending(self) -> bool:
        return bool(lib.fr_loop_pending(self._ptr))

    @property
    def state(self) -> str:
        return STATE_NAMES[lib.fr_loop_state(self._ptr)]

    @property
    def trip_cause(self) -> str:
        name = trip_name(lib.fr_loop_trip_cause(self._ptr))
        if name == "backend":
            return self.backend.trip_detail() or name  # e.g. the link's "link_crc"
        return name

    @property
    def ticks(self) -> int:
        return int(lib.fr_loop_ticks(self._ptr))

    @property
    def output_unknown(self) -> bool:
        """The last write and its safe-off both failed: the output may hold
        torque (every tick tries the zero write again)."""
        return bool(lib.fr_loop_output_unknown(self._ptr))

    @property
    def catch_waiting(self) -> bool:
        """A catch request waits for the window (as of the last tick)."""
        return bool(lib.fr_loop_catch_waiting(self._ptr))

    def catch_counts(self) -> tuple[int, int, int]:
        """(catch requests taken, gave up, the number of the last that gave up)."""
        r, t, n = (ffi.new("uint64_t *") for _ in range(3))
        lib.fr_loop_catch_counts(self._ptr, r, t, n)
        return int(r[0]), int(t[0]), int(n[0])

    def counts(self) -> tuple[int, int, int]:
        """(engagements, trips, parameter sets taken) since the loop was made,
        each counted once its record is in the ring: these count even when
        the ring dropped the records that show them."""
        e, t, p = (ffi.new("uint64_t *") for _ in range(3))
        lib.fr_loop_counts(self._ptr, e, t, p)
        return int(e[0]), int(t[0]), int(p[0])

    def stats(self) -> dict:
        st = ffi.new("fr_stats *")
        lib.fr_loop_get_stats(self._ptr, st)
        n = int(st.ticks)
        return {
            "ticks": n,
            "overruns": int(st.overruns),
            "late_ticks": int(st.late_ticks),
            "clamped": int(st.clamped),
            "params_applied": int(st.params_applied),
            "wake_latency_ns": {
                "min": int(st.lat_min_ns) if n else 0,
                "mean": st.lat_sum_ns / n if n else 0.0,
                "max": int(st.lat_max_ns) if n else 0,
            },
            "compute_ns": {
                "min": int(st.comp_min_ns) if n else 0,
                "mean": st.comp_sum_ns / n if n else 0.0,
                "max": int(st.comp_max_ns) if n else 0,
            },
            "latency_hist_us": np.frombuffer(ffi.buffer(st.lat_hist), dtype=np.uint64).copy(),
            "compute_hist_us": np.frombuffer(ffi.buffer(st.comp_hist), dtype=np.uint64).copy(),
            # log-spaced (furuta_rt.runtime.timing): counts, worst (tick, ns) pairs
            "log_hist": {
                k: np.frombuffer(ffi.buffer(getattr(st, k)), dtype=np.uint64).copy()
                for k in ("lat_log", "comp_log", "io_log")
            },
            "worst": {
                k: sorted(
                    ((int(w.tick), int(w.ns)) for w in getattr(st, k) if w.ns >= 0),
                    key=lambda tw: (-tw[1], tw[0]),
                )
                for k in ("worst_lat", "worst_comp", "worst_io")
            },
            "catch": {
                k: int(getattr(st, "catch_" + k))
                for k in ("requests", "window_ticks", "timeouts", "waiting", "count")
            },
            "io_count": int(st.io_count),
            "io_max_ns": int(st.io_max_ns) if st.io_count else 0,
        }

    def last_record(self) -> np.ndarray:
        rec = records(1)
        lib.fr_loop_last_record(self._ptr, _rec_ptr(rec))
        return rec[0]

    def attach_ring(self, ring: Optional[Ring]) -> None:
        self.ring = ring
        lib.fr_loop_attach_ring(self._ptr, ring.ptr if ring else ffi.NULL)

    # clocks
    def run(self, n: int, out: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]:
        """Free-run: n ticks back to back in one C call."""
        buf = records(n) if out is None else out
        wall = ffi.new("double *")
        check(
            lib.fr_loop_run(self._ptr, n, _rec_ptr(buf), wall),
            "free-run",
            "free-run needs a simulated backend and no running real-time thread",
        )
        return buf, float(wall[0])

    def stepped(
        self,
        n: int,
        wake_late_ns: Optional[Sequence[int]] = None,
        compute_ns: Optional[Sequence[int]] = None,
    ) -> np.ndarray:
        """Stepped: n ticks on a virtual clock (deterministic)."""
        buf = records(n)
        late = ffi.NULL if wake_late_ns is None else ffi.new("int64_t[]", list(wake_late_ns))
        comp = ffi.NULL if compute_ns is None else ffi.new("int64_t[]", list(compute_ns))
        check(
            lib.fr_loop_stepped(self._ptr, n, late, comp, _rec_ptr(buf)),
            "stepped run",
            "stepped mode needs a simulated backend and no running real-time thread",
        )
        return buf

    def start_rt(
        self,
        priority: int,
        cpu: int = -1,
        stack_kib: int = 256,
        require_realtime: bool = True,
        hold_dma_latency: bool = True,
    ) -> dict:
        rp = ffi.new("fr_rt_params *")
        rp.priority, rp.cpu, rp.stack_kib = priority, cpu, stack_kib
        rp.require_realtime = int(require_realtime)
        rp.hold_dma_latency = int(hold_dma_latency)
        info = ffi.new("fr_rt_info *")
        rc = lib.fr_rt_start(self._ptr, rp, info)
        message = ffi.string(info.message).decode().strip()
        if rc == lib.FR_EPERM:
            raise PermissionError(
                "the real-time loop needs privileges: "
                + message
                + " "
                + RT_LIMITS_HINT
                + " Or set loop.require_realtime: false to run without them."
            )
        check(
            rc,
            "start the real-time thread",
            "check loop.priority (1..99) and loop.stack_kib (64..65536)",
        )
        self.rt_info = {
            "policy": "SCHED_FIFO" if info.fifo else "SCHED_OTHER",
            "priority": int(info.priority),
            "mlocked": bool(info.mlocked),
            "dma_latency_held": bool(info.dma_latency_held),
            "pinned": bool(info.pinned),
            "degraded": bool(info.degraded),
            "message": message,
        }
        return self.rt_info

    def stop_rt(self, timeout_s: Optional[float] = None) -> bool:
        """Stop the RT thread (its last tick writes zero torque).  Waits in
        small sleeps, so signals are handled meanwhile; with ``timeout_s``
        gives up on a thread stuck in the backend (False) and leaves it."""
        if not lib.fr_rt_alive(self._ptr):
            return True
        lib.fr_rt_request_stop(self._ptr)
        end = None if timeout_s is None else time.monotonic() + timeout_s
        while lib.fr_rt_alive(self._ptr):
            if end is not None and time.monotonic() >= end:
                return False
            time.sleep(0.002)
        lib.fr_rt_stop(self._ptr)  # joins a thread that has left its loop
        return True

    @property
    def rt_alive(self) -> bool:
        return bool(lib.fr_rt_alive(self._ptr))


# ---- batches of free-run experiments ------------------------------------------


class BatchResults(Sequence[Any]):
    """The ``fr_batch_result[n]`` of one batch call, owned here.

    cffi's item ``out[i]`` of an array made by ``ffi.new`` does not keep the
    array alive: kept past the array (a list of items returned from a
    helper), it reads freed memory once anything else allocates.  Each item
    taken from here is its own copy (an owning ``fr_batch_result *``), so it
    outlives this sequence and the array.
    """

    def __init__(self, arr: Any, n: int) -> None:
        self._arr = arr
        self._n = n

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self._n))]
        j = int(i) + self._n if int(i) < 0 else int(i)
        if not 0 <= j < self._n:
            raise IndexError(f"batch result {i} of {self._n}")
        return ffi.new("fr_batch_result *", self._arr[j])


def batch_run(exps: Any, n: int, lanes: int = 4) -> tuple[BatchResults, float]:
    """Run n ``fr_batch_exp`` in one call (csrc/batch.c); returns the n
    results (each item an owned copy: see :class:`BatchResults`) and the
    wall time of the call (s)."""
    out = ffi.new("fr_batch_result[]", max(n, 1))
    wall = ffi.new("double *")
    check(
        lib.fr_batch_run(exps if n else ffi.NULL, n, lanes, out, wall),
        "batch run",
        f"lanes must be 1..{lib.FR_BATCH_MAX_LANES}",
    )
    return BatchResults(out, n), float(wall[0])


# ---- the ring ---------------------------------------------------------------


class Ring:
    """The SPSC log ring; the consumer side reads through numpy views."""

    def __init__(self, ptr: Any, name: Optional[str], owner: bool) -> None:
        self._ptr = ffi.gc(ptr, lib.fr_ring_close)
        self.name = name
        self.owner = owner
        cap = int(lib.fr_ring_capacity(ptr))
        self.capacity = cap
        self.owner_uid = int(lib.fr_ring_owner(ptr))
        raw = ffi.buffer(lib.fr_ring_slots(ptr), cap * RECORD_DTYPE.itemsize)
        self._slots = np.frombuffer(raw, dtype=RECORD_DTYPE)
        self._slots.flags.writeable = False

    @classmethod
    def create(cls, capacity: int, name: Optional[str] = None) -> Ring:
        out = ffi.new("fr_ring **")
        cname = ffi.NULL if name is None else name.encode()
        rc = lib.fr_ring_create(cname, capacity, out)
        if rc == lib.FR_ESYS and ffi.errno == errno.EEXIST:
            raise CoreError(
                f"create log ring {name}",
                rc,
                f"/dev/shm{name} exists and cannot be removed: another user made "
                "it (a run that must not share this runtime directory, or someone "
                "trying to read or break the log); remove it as root",
            )
        check(
            rc,
            f"create log ring {name or '(private)'}",
            "capacity must be a power of two >= 2; check /dev/shm is writable",
        )
        return cls(out[0], name, True)

    @classmethod
    def open(cls, name: str, consumer: bool = True) -> Ring:
        """Open another process's ring: as its consumer, or as an observer."""
        out = ffi.new("fr_ring **")
        rc = lib.fr_ring_open(name.encode(), int(consumer), out)
        if rc == lib.FR_ESTATE:
            raise FileNotFoundError(f"no log ring {name}: is the loop running?")
        check(
            rc,
            f"open log ring {name}",
            "the segment is not a furuta-rt ring of this version, "
            "or group or others may write it (then it is not the daemon's)",
        )
        return cls(out[0], name, False)

    @property
    def ptr(self) -> Any:
        return self._ptr

    @property
    def write_count(self) -> int:
        return int(lib.fr_ring_write_count(self._ptr))

    @property
    def read_count(self) -> int:
        return int(lib.fr_ring_read_count(self._ptr))

    @property
    def drops(self) -> int:
        return int(lib.fr_ring_drop_count(self._ptr))

    def push(self, rec: np.ndarray) -> bool:
        """Producer side, for tests: False if the ring was full."""
        one = np.ascontiguousarray(np.atleast_1d(rec).astype(RECORD_DTYPE))
        return lib.fr_ring_push(self._ptr, _rec_ptr(one)) == 0

    def drain(self, max_records: Optional[int] = None) -> np.ndarray:
        """Consume what is there: a copy out of the numpy view of the slots."""
        r, w = self.read_count, self.write_count
        n = w - r
        if max_records is not None:
            n = min(n, max_records)
        if n <= 0:
            return records(0)
        idx = (r + np.arange(n)) & (self.capacity - 1)
        out = self._slots[idx]  # fancy indexing copies
        check(lib.fr_ring_consume(self._ptr, r + n), "consume ring")
        return out

    def _observe(self, first: int, n: int) -> tuple[np.ndarray, int]:
        """Copy records first..first+n-1 and keep those no producer write
        can have touched meanwhile (fr_ring_observe); returns (records, lost)."""
        buf = records(n)
        lost = ffi.new("size_t *")
        kept = int(lib.fr_ring_observe(self._ptr, first, n, _rec_ptr(buf), lost))
        return buf[:kept], int(lost[0])

    def peek_since(self, seen: int) -> tuple[np.ndarray, int, int]:
        """Observe without consuming: the intact records from write count
        ``seen`` on; returns (records, new seen, records lost to overwrite)."""
        w0 = self.write_count
        first = max(seen, w0 - self.capacity)
        lost = first - seen
        if w0 <= first:
            return records(0), w0, lost
        out, torn = self._observe(first, w0 - first)
        return out, w0, lost + torn

    def peek_latest(self, n: int) -> np.ndarray:
        """Observe without consuming: the newest n intact records."""
        w0 = self.write_count
        n = min(n, w0, self.capacity)
        if n <= 0:
            return records(0)
        return self._observe(w0 - n, n)[0]

    def unlink(self) -> None:
        if self.name and self.owner:
            lib.fr_ring_unlink(self.name.encode())
