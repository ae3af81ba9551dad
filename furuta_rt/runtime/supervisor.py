"""The supervisor: the state machine around the real-time loop.

    DISARMED --arm--> ARMED --the tick engaged--> ENGAGED --trip--> TRIPPED
        ^               |                            |                 |
        +-disarm/timeout+-------------disarm---------+-------arm-------+ (to ARMED)
    any --stop--> STOPPING --loop stopped, log closed--> STOPPED

Arm (arming.mode catch) posts a catch request to the C loop, which decides
in its tick: it counts the consecutive ticks the pendulum is inside the
catch window (|q2| and both speed estimates small) and engages in the tick
that makes ``arming.catch_hold_s``, t = 0 of the trajectory; or, with
``arming.timeout_s``, gives up in the tick (FR_RECF_CATCH_TIMEOUT: back to
DISARMED).  The state is ENGAGED once a record flagged FR_RECF_ENGAGED
shows it.  The supervisor only posts the request and observes.  The C loop trips by
itself (hard limits, a missing heartbeat) and flags the tripping tick
FR_RECF_TRIPPED; the supervisor latches TRIPPED until the next arm.  The
loop's engage and trip counters back the records up: a trip whose record
the ring dropped is seen all the same.

With arming.mode swing_up, arm asks the loop at once: the C tick swings the
pendulum up and switches to the controller at the catch (ENGAGED once the
catch's record, flagged FR_RECF_ENGAGED and FR_RECF_CAUGHT, shows it); the
tick's other switches (FR_RECF_FELL, FR_RECF_RESTED) are events here, and
with swing_up.let_down the end of a run and disarm let the pendulum down
first (DISARMED at the FR_RECF_RESTED record).

One supervision cycle (``cycle``): feed the heartbeat, drain the ring, hand
the records to the drain thread that writes the run log (drain.py), advance
the state machine.  Nothing here knows about sockets
or signals (daemon.py does).
"""

from __future__ import annotations

import contextlib
import enum
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence

import numpy as np

from furuta_rt import params
from furuta_rt.config.types import Config
from furuta_rt.core import CoreError, Loop, Ring, lib, records, trip_name
from furuta_rt.engine import experiment, logs
from furuta_rt.hw import backends
from furuta_rt.runtime import changes, dirs, simcmd, status
from furuta_rt.runtime.drain import LogThread
from furuta_rt.runtime.errors import OutputUnknown, SupervisorError
from furuta_rt.runtime.realtime import StatusLine, keep_off_cpu, loop_summary
from furuta_rt.runtime.realtime import start as start_rt

#: the RT tick counter standing still this long is a stalled loop (status, event)
STALL_AFTER_S = 0.25
#: at the stop, zero torque is retried this often for this long before the
#: output is declared unknown (the amplifier's charge pump is then what stops it)
ZERO_RETRY_S, ZERO_RETRIES = 0.1, 20
OUTPUT_UNKNOWN_MSG = (
    "OUTPUT UNKNOWN: the backend refused the zero-torque write (device "
    "gone or I/O failing): the amplifier may still drive the motor. Cut "
    "its power or its enable now; with backend.s626.charge_pump wired "
    "(docs/safety.md) it is disabled already"
)


class State(str, enum.Enum):
    DISARMED = "DISARMED"
    ARMED = "ARMED"
    ENGAGED = "ENGAGED"
    TRIPPED = "TRIPPED"
    STOPPING = "STOPPING"
    STOPPED = "STOPPED"


class Supervisor:
    def __init__(
        self,
        cfg: Config,
        *,
        auto_arm: bool = False,
        stop_after_s: Optional[float] = None,
        disarm_after_s: float = 0.0,
        warn: Callable[[str], None] = lambda m: None,
        status: Optional[StatusLine] = None,
        keep_records: bool = False,
    ) -> None:
        self.cfg = cfg
        self.auto_arm = auto_arm
        self.stop_after_s = stop_after_s
        self.disarm_after_s = disarm_after_s
        self.warn = warn
        self.status_line = status
        self.keep_records = keep_records
        self.state = State.STOPPED
        self.trip_cause = "none"
        self.log_path: Optional[Path] = None
        self.kept: List[np.ndarray] = []
        self.last: Optional[np.void] = None
        self.events: List[Dict[str, Any]] = []
        self._pending: List[np.ndarray] = []
        self._catch_timeouts_seen = 0
        self._catch_request = 0  # the number our catch request gets when taken
        self._last_flush = 0.0
        self._worst_latency_ns = 0
        self._staged: Optional[Dict[str, Any]] = None
        self._engages_seen = 0
        self._trips_seen = 0
        self._engage_requested = False
        self._params_target = 0
        self._disturb_until = 0.0
        self._swing_deadline = 0.0  # arming.mode swing_up: give up after swing_up.timeout_s
        self._letting_down = False
        self.catches = 0
        self.falls = 0
        self.loop: Optional[Loop] = None
        self.ring: Optional[Ring] = None
        self.log: Optional[LogThread] = None
        self.output_unknown = False
        self._ticks_seen = -1
        self._ticks_at = time.monotonic()
        self.stalled = False
        self._disk_warned = False
        self._restore_affinity: Callable[[], None] = lambda: None

    # ---- life cycle ----------------------------------------------------------

    def start(self) -> None:
        """Open the backend, the ring and the run log, then start the RT thread
        (zero torque, DISARMED).  A failure at any step undoes the steps before
        it: the ring is unlinked, the backend left at zero torque."""
        cfg = self.cfg
        dirs.reclaim_rings()  # of runs that died before they could unlink theirs
        backend = backends.open_backend(cfg, starting=True)
        with contextlib.ExitStack() as undo:  # on failure: in reverse order
            undo.callback(backend.safe_off)
            self.loop = experiment.build_loop(cfg, backend)
            self.ring = ring = Ring.create(cfg.loop.ring_capacity, dirs.ring_name(cfg))
            undo.callback(ring.unlink)
            self.loop.attach_ring(ring)
            self.log = log = LogThread(logs.create_run(dirs.log_dir(cfg), cfg, logs.header(cfg)))
            self.log_path = log.path
            undo.callback(log.close)
            self._restore_affinity = keep_off_cpu(cfg.loop.cpu)  # the loop's CPU is its own
            undo.callback(self._restore_affinity)
            try:
                info = start_rt(self.loop, cfg, self.warn)
            except Exception as e:
                log.event("start_failed", error=str(e))
                raise
            undo.pop_all()
        self.state = State.DISARMED
        self._event("start", rt=info)  # the scheduling the loop got
        if self.auto_arm:
            self.arm()

    def stop(self) -> None:
        """Zero torque, stop the loop, flush and close the log."""
        if self.state == State.STOPPED or self.loop is None:
            return
        self.state = State.STOPPING
        self.loop.stop_rt()  # its last tick writes zero torque, and is recorded
        self._restore_affinity()
        self._drain()
        self._flush(force=True)
        assert self.ring is not None
        summary = loop_summary(
            self.loop, self.ring, self.records() if self.keep_records else records(0)
        )
        zeroed = False
        try:
            zeroed = self._zero_output()
            if not zeroed:
                self._mark_output_unknown("stop")
            self._event(
                "stop",
                ticks=summary["ticks"],
                overruns=summary["overruns"],
                ring_drops=summary["ring_drops"],
                output_zeroed=zeroed,
                timing=summary["timing"],
            )
        finally:  # the log and the ring are closed even if the backend fails
            self.ring.unlink()
            if self.log and not self.log.close():
                self.warn(
                    f"the run log {self.log_path} was not fully written within 5 s "
                    "(a stuck disk?); it is readable up to its last complete block"
                )
            if self.status_line:
                self.status_line.close()
            self.state = State.STOPPED
        if not zeroed:
            raise OutputUnknown(OUTPUT_UNKNOWN_MSG)

    def _zero_output(self) -> bool:
        """safe-off, retried at a bounded rate; False if it never succeeded."""
        assert self.loop is not None
        for i in range(ZERO_RETRIES):
            try:
                self.loop.backend.safe_off()
                return True
            except CoreError:
                if i + 1 < ZERO_RETRIES:
                    time.sleep(ZERO_RETRY_S)
        return False

    def _mark_output_unknown(self, where: str) -> None:
        if not self.output_unknown:
            self.output_unknown = True
            self._event("output_unknown", where=where)
            self.warn(OUTPUT_UNKNOWN_MSG)

    def emergency_off(self) -> None:
        """Zero torque now, from a signal handler: no log flush.  Does not
        wait for an RT thread stuck in the backend beyond 0.2 s: zero is
        written from here then (the process exits right after)."""
        if self.loop is not None:
            self.loop.trip()
            self.loop.stop_rt(timeout_s=0.2)
            try:
                self.loop.backend.safe_off()
            except CoreError:
                self.warn(OUTPUT_UNKNOWN_MSG)

    # ---- requests ---------------------------------------------------------------

    def arm(self) -> None:
        if self.state in (State.ENGAGED, State.ARMED):
            return
        if self.state not in (State.DISARMED, State.TRIPPED):
            raise SupervisorError(f"cannot arm while {self.state.value}")
        if self.cfg.arming.mode == "swing_up":
            self._arm_swing_up()
            return
        assert self.loop is not None
        # the tick engages at the catch (or gives up at arming.timeout_s): control
        # may run from any tick on, before a record shows it
        self._catch_request = self.loop.catch_counts()[0] + 1  # we are the only poster
        self.loop.arm_on_catch()
        self.trip_cause = "none"
        self._engage_requested = True
        self.state = State.ARMED
        self._event("arm_requested")

    def _arm_swing_up(self) -> None:
        """arming.mode swing_up: the loop swings the pendulum up from hanging
        and switches to the controller in the tick (ENGAGED at the catch)."""
        assert self.loop is not None
        self.loop.arm()
        self.trip_cause = "none"
        self._engage_requested = True
        self._swing_deadline = time.monotonic() + self.cfg.swing_up.timeout_s
        self.state = State.ARMED
        self._event("arm_requested", mode="swing_up")

    def disarm(self) -> None:
        if self.state in (State.STOPPING, State.STOPPED):
            raise SupervisorError(f"cannot disarm while {self.state.value}")
        assert self.loop is not None
        if self.cfg.swing_up.let_down and self.state == State.ENGAGED and not self._letting_down:
            self._let_down()  # DISARMED once a record shows the pendulum at rest
            return
        self._letting_down = False
        self._swing_deadline = 0.0
        self.loop.disarm()
        self._engage_requested = False
        if self.state != State.DISARMED:
            self.state = State.DISARMED
            self._event("disarm")

    def request_stop(self, reason: Optional[str] = None) -> None:
        if self.state not in (State.STOPPING, State.STOPPED):
            if reason:
                self._event("stop_requested", reason=reason)
            self.state = State.STOPPING

    def set(self, assignments: Sequence[str]) -> Dict[str, Any]:
        """Validate a runtime change in Python; the RT thread applies it at
        one tick boundary as one set.  Returns the changed values."""
        if not assignments:
            raise SupervisorError("nothing to set: give KEY.PATH=VALUE")
        assert self.loop is not None
        if self._staged is not None or self.loop.pending:
            raise SupervisorError(changes.pending_message(self._staged))
        new, changed, old = changes.prepare(
            self.cfg, assignments, engaged=self.state == State.ENGAGED or self._engage_requested
        )
        self._params_target = self.loop.counts()[2] + 1  # nothing is pending: stable
        self.loop.stage(params.loop_params(new), params.safety_params(new))
        self.cfg = new
        self._staged = {"changes": changed, "old": old}
        return changed

    def sim(
        self,
        disturb: Optional[Sequence[float]] = None,
        for_s: float = 0.1,
        state: Optional[Sequence[float]] = None,
        stall_s: Optional[float] = None,
        hold: Optional[Sequence[Optional[float]]] = None,
        release: bool = False,
    ) -> Dict[str, Any]:
        """A simulated rig only (the sim backend or the simulated board): push
        it (a torque on each joint for ``for_s``), place it in a state [q1, q2,
        dq1, dq2], hold joints [q1, q2] (None: free) or release them, or (sim
        backend) stall the RT thread's next read for ``stall_s``."""
        assert self.loop is not None
        out = simcmd.apply(
            self.loop.backend,
            self.cfg,
            disturb=disturb,
            for_s=for_s,
            state=state,
            stall_s=stall_s,
            hold=hold,
            release=release,
        )
        if "state" in out:
            self._event("sim_state", x=out["state"])
        if "release" in out:
            self._event("sim_release")
        if "hold" in out:
            self._event("sim_hold", q=out["hold"])
        if "stall_s" in out:
            self._event("sim_stall", stall_s=out["stall_s"])
        if "disturb" in out:
            self._disturb_until = time.monotonic() + for_s
            self._event("sim_disturb", tau_nm=out["disturb"], for_s=for_s)
        return out

    # ---- the cycle ----------------------------------------------------------------

    def cycle(self) -> None:
        assert self.loop is not None
        if self.state == State.STOPPED:
            return
        self.loop.heartbeat()
        if self._disturb_until and time.monotonic() >= self._disturb_until:
            rig = backends.sim_rig(self.cfg, self.loop.backend)
            if rig is not None:
                rig.end_push()
            self._disturb_until = 0.0
        self._drain()
        self._flush()
        self._watch_health()
        if self.state == State.STOPPING:
            self.stop()
            return
        if (
            self._swing_deadline
            and self.state == State.ARMED
            and self._engage_requested
            and time.monotonic() > self._swing_deadline
        ):
            self._event("swing_up_timeout", timeout_s=self.cfg.swing_up.timeout_s)
            self.disarm()
        if not self.loop.rt_alive:  # pragma: no cover - the thread only ends on stop
            self.warn("the real-time thread ended; stopping")
            self.request_stop()

    def _watch_health(self) -> None:
        """What the records alone do not say: a tick counter that stopped (a
        stalled loop), an output that could not be zeroed, a disk that refuses
        the log."""
        assert self.loop is not None
        now = time.monotonic()
        ticks = self.loop.ticks
        if ticks != self._ticks_seen:
            if self.stalled:
                self._event("loop_resumed", stalled_s=round(now - self._ticks_at, 3), tick=ticks)
            self._ticks_seen, self._ticks_at, self.stalled = ticks, now, False
        elif not self.stalled and now - self._ticks_at > STALL_AFTER_S and self.loop.rt_alive:
            self.stalled = True
            self._event("loop_stalled", tick=ticks)
            self.warn(
                f"the real-time loop is stalled: no tick for {now - self._ticks_at:.2f} s "
                "(a stuck driver or backend?); the torque last written is held"
            )
        if self.loop.output_unknown:
            self._mark_output_unknown("tick")
        if self.log and not self._disk_warned and self.log.failed_blocks:
            self._disk_warned = True
            self.warn(
                f"the disk refused the run log ({self.log.error}): {self.log_path} is "
                "incomplete from here on; free space in the log directory"
            )

    def _drain(self) -> None:
        assert self.ring is not None and self.loop is not None
        # read before draining: every engagement, trip and parameter set these
        # counted has its record in the ring already, or dropped
        engages, trips, sets = self.loop.counts()
        timeouts = self.loop.catch_counts()[1]
        chunk = self.ring.drain()
        if len(chunk):
            self._pending.append(chunk)
            if self.keep_records:
                self.kept.append(chunk)
            self._worst_latency_ns = max(
                self._worst_latency_ns, int(chunk["wake_latency_ns"].max())
            )
            self.last = chunk[-1]
            self._observe(chunk)
            if self.status_line:
                self.status_line.update(
                    self.last, int(self.last["overruns"]), self._worst_latency_ns / 1e3
                )
        self._reconcile(engages, trips, sets, timeouts)

    def _observe(self, chunk: np.ndarray) -> None:
        """Advance the state machine over the new records, tick by tick: the
        C loop flags the tick that engaged (t = 0) and the tick that tripped
        (both in one tick when the engaging tick trips)."""
        flags = chunk["flags"]
        if self._staged is not None:
            hit = np.nonzero(flags & lib.FR_RECF_PARAMS)[0]
            if len(hit):
                self._event("set", applied_at_tick=int(chunk["tick"][hit[0]]), **self._staged)
                self._staged = None
        marks = np.nonzero(flags & (lib.FR_RECF_ENGAGED | lib.FR_RECF_TRIPPED | MARK_FLAGS))[0]
        start = 0
        for i in (int(j) for j in marks):
            rec = chunk[i]
            if rec["flags"] & lib.FR_RECF_ENGAGED:
                self._engages_seen += 1
                self._on_engaged(int(rec["tick"]))
            if rec["flags"] & SWITCH_FLAGS:
                self._on_switch(rec)
            if rec["flags"] & lib.FR_RECF_CATCH_TIMEOUT:
                self._catch_timeouts_seen += 1
                self._on_catch_timeout(int(rec["tick"]))
            if rec["flags"] & lib.FR_RECF_TRIPPED:
                self._trips_seen += 1
                self._on_trip(
                    trip_name(int(rec["trip_cause"])),
                    tick=int(rec["tick"]),
                    t=float(rec["t"]),
                    q1=float(rec["q1_m"]),
                    q2=float(rec["q2_m"]),
                )
            start = i + 1
        rest = chunk[start:]  # after the last mark: what the state machine watches
        if self.state == State.ENGAGED:
            engaged = rest[rest["state"] == lib.FR_STATE_ENGAGED]
            if len(engaged):
                t = float(engaged["t"][-1])
                if self._letting_down:
                    pass  # the let-down ends with a FR_RECF_RESTED record
                elif self.stop_after_s is not None and t >= self.stop_after_s - 1e-9:
                    self._event("duration_reached", t=t)
                    if self.cfg.swing_up.let_down:
                        self._let_down()
                    else:
                        self.request_stop()
                elif self.disarm_after_s and t >= self.disarm_after_s - 1e-9:
                    self.disarm()

    def _reconcile(self, engages: int, trips: int, sets: int, timeouts: int) -> None:
        """What the counters show and the records did not (the ring dropped
        them): a trip is never missed, an engagement and an applied set are
        noticed all the same."""
        assert self.loop is not None
        if engages > self._engages_seen:
            self._engages_seen = engages
            self._on_engaged(None)
        if trips > self._trips_seen:
            self._trips_seen = trips
            self._on_trip(self.loop.trip_cause, tick=None)
        if timeouts > self._catch_timeouts_seen:
            self._catch_timeouts_seen = timeouts
            self._on_catch_timeout(None)
        if self._staged is not None and sets >= self._params_target:
            self._event("set", applied_at_tick=None, **self._staged)  # record dropped
            self._staged = None

    def _on_engaged(self, tick: Optional[int]) -> None:
        if self.state == State.ARMED and self._engage_requested:
            self._engage_requested = False
            self.state = State.ENGAGED
            self._event("engage", tick=tick)

    def _on_catch_timeout(self, tick: Optional[int]) -> None:
        """The tick gave the catch request up (arming.timeout_s): ours, not one
        before a disarm and a new arm (its record may come after the arm)."""
        mine = self.loop is not None and self.loop.catch_counts()[2] >= self._catch_request
        if self.state == State.ARMED and self._engage_requested and mine:
            self._engage_requested = False
            self.state = State.DISARMED
            self._event("arm_timeout", timeout_s=self.cfg.arming.timeout_s, tick=tick)

    @property
    def letting_down(self) -> bool:
        """A disarm's let-down runs: ENGAGED until a record shows the rest."""
        return bool(self._letting_down)

    def _let_down(self) -> None:
        assert self.loop is not None
        self.loop.let_down()
        self._letting_down = True
        self._event("let_down")

    def _on_switch(self, rec: np.void) -> None:
        """The tick's mode switches (swing-up -> controller, back, the
        let-down's end), each an event."""
        f = int(rec["flags"])
        where = {
            "tick": int(rec["tick"]),
            "t": float(rec["t"]),
            "q1": float(rec["q1_m"]),
            "q2": float(rec["q2_m"]),
            "dq2": float(rec["dq2_est"]),
        }
        if f & lib.FR_RECF_CAUGHT:
            self.catches += 1
            self._swing_deadline = 0.0
            self._event("caught", **where)
        if f & lib.FR_RECF_FELL:
            self.falls += 1
            self._event("fell", **where)
        if f & lib.FR_RECF_RESTED and self.state not in (State.STOPPING, State.STOPPED):
            self._letting_down = False
            self.state = State.DISARMED
            self._event("let_down_done", **where)
            if self.auto_arm:  # an experiment ends with the pendulum at rest
                self.request_stop()

    def _on_trip(self, cause: str, **where: Any) -> None:
        if cause == "backend" and self.loop is not None:
            cause = self.loop.trip_cause  # named by the backend, e.g. "link_crc"
        self._engage_requested = False
        self._letting_down = False
        self._swing_deadline = 0.0
        if self.state == State.STOPPING:  # on record, but stopping goes on
            self._event("trip", cause=cause, **where)
            return
        self.trip_cause = cause
        self.state = State.TRIPPED
        self._event("trip", cause=self.trip_cause, **where)
        if self.auto_arm:  # an experiment ends at a trip
            self.request_stop()

    def _flush(self, force: bool = False) -> None:
        now = time.monotonic()
        if not self._pending or (
            not force and now - self._last_flush < self.cfg.log.flush_interval_s
        ):
            return
        if self.log:  # the last flush (stop) is kept even when the disk is behind
            self.log.records(np.concatenate(self._pending), keep=force)
        self._pending = []
        self._last_flush = now

    def _event(self, kind: str, **data: Any) -> None:
        ev = {"event": kind, "state": self.state.value, **data}
        self.events.append(ev)
        if self.log:
            self.log.event(kind, state=self.state.value, **data)

    # ---- what it reports ------------------------------------------------------------

    def records(self) -> np.ndarray:
        return np.concatenate(self.kept) if self.kept else records(0)

    def status(self) -> Dict[str, Any]:
        """What `furuta-rt status` shows (runtime/status.py)."""
        return status.of(self)

    @property
    def log_records_written(self) -> int:
        return self.log.records_written if self.log else 0


#: the records of the tick's mode switches
SWITCH_FLAGS = lib.FR_RECF_CAUGHT | lib.FR_RECF_FELL | lib.FR_RECF_RESTED
#: the records the state machine acts on besides engagements and trips
MARK_FLAGS = SWITCH_FLAGS | lib.FR_RECF_CATCH_TIMEOUT
