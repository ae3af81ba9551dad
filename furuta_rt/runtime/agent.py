"""The daemon's supervisor with what an agent on the rig needs (furuta_rt/rig,
docs/envs.md "On the rig through the daemon"): the action slot of
``controller.kind: external`` (furuta_rt/runtime/action.py), and ``rest``,
the pendulum let down by itself from any state (an env's reset).

A subclass, so that the supervisor's state machine stays in one place
(supervisor.py) and this stays out of its way: the slot is made and attached
once the loop runs (zero torque, DISARMED: the kind runs only once armed;
the attach is atomic, csrc/action.h), unlinked after the loop stopped."""

from __future__ import annotations

from typing import Optional

from furuta_rt.runtime import action
from furuta_rt.runtime.errors import SupervisorError
from furuta_rt.runtime.supervisor import State, Supervisor


class AgentSupervisor(Supervisor):
    action: Optional[action.ActionSlot] = None
    _rest_pending = False

    def start(self) -> None:
        super().start()
        assert self.loop is not None
        try:
            self.action = action.create_for(self.cfg, self.loop)
        except Exception:
            self.stop()
            raise
        if self.action is not None:
            self._event("action_slot", name=self.action.name)

    def stop(self) -> None:
        try:
            super().stop()
        finally:
            if self.action is not None and self.state == State.STOPPED:
                self.action.unlink()

    def rest(self) -> None:
        """Bring the pendulum to rest, hanging, by itself: ENGAGED lets it
        down as disarm does; from DISARMED, ARMED or TRIPPED the loop engages
        and is let down at once (the tick's let-down: the energy out, the arm
        pulled towards 0).  DISARMED once a record shows the rest
        (FR_RECF_RESTED, the let-down's end)."""
        if not self.cfg.swing_up.let_down:
            raise SupervisorError("rest needs swing_up.let_down: true (the tick's let-down)")
        if self.state in (State.STOPPING, State.STOPPED):
            raise SupervisorError(f"cannot rest while {self.state.value}")
        assert self.loop is not None
        if self.letting_down:
            return
        if self.state == State.ENGAGED:
            self._let_down()
            return
        if self.state == State.ARMED:
            self.disarm()
        self.loop.arm()  # engaged at the next tick; the let-down is asked in cycle()
        self._rest_pending = True
        self._letting_down = True
        self.trip_cause = "none"
        self.state = State.ENGAGED
        self._event("rest_requested")

    def cycle(self) -> None:
        super().cycle()
        if not self._rest_pending or self.loop is None:
            return
        if self.state != State.ENGAGED:  # tripped or stopped meanwhile
            self._rest_pending = False
        elif self.loop.state == "ENGAGED":
            # only now: a let-down request taken by an IDLE loop is a disarm
            self._rest_pending = False
            self.loop.let_down()
            self._event("let_down")
