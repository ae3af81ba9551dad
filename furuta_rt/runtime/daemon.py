"""The process around the supervisor: its control socket's requests, signals,
sd_notify.  The socket server itself is :mod:`furuta_rt.runtime.server`.

``furuta-rt run`` (foreground experiment: arms by itself once the catch
window holds, stops after ``experiment.duration_s``) and ``furuta-rt
daemon`` (service: waits for ``arm``) are both :func:`serve`.

The control socket is a Unix stream socket, mode 0660, in the runtime
directory.  A client sends one JSON object per line and gets one JSON
object back: ``{"cmd": "status" | "arm" | "disarm" | "rest" | "stop" | "set",
"set": ["KEY.PATH=VALUE", ...]}`` -> ``{"ok": true, ...}`` or
``{"ok": false, "error": "..."}``.  The peer's credentials (SO_PEERCRED)
are checked against the daemon's own user, ``daemon.allow_users`` and
``daemon.allow_groups``; a malformed request gets an error reply and never
reaches the loop.
"""

from __future__ import annotations

import logging
import os
import signal
import time
from typing import Any, Callable, Dict, Optional

from furuta_rt import config, safestop
from furuta_rt.config.types import Config
from furuta_rt.config.yamlio import brief
from furuta_rt.runtime import dirs, simcmd
from furuta_rt.runtime.agent import AgentSupervisor
from furuta_rt.runtime.notify import Notifier, WatchdogGate
from furuta_rt.runtime.realtime import StatusLine
from furuta_rt.runtime.server import Access, ControlServer, ServerError
from furuta_rt.runtime.supervisor import State, Supervisor, SupervisorError

#: the daemon cannot start (its control socket); the message says what to do
DaemonError = ServerError

#: the daemon's own log (state changes, trips, warnings, the socket): the
#: `daemon` command sends it to stderr, where journald takes it
log = logging.getLogger("furuta_rt.daemon")


# ---- serve ----------------------------------------------------------------------


def handler(sup: Supervisor) -> Callable[[Dict[str, Any]], Dict[str, Any]]:
    def handle(req: Dict[str, Any]) -> Dict[str, Any]:
        try:
            return answer(req)
        except (SupervisorError, config.ConfigError, ValueError, TypeError) as e:
            msg = str(e)  # bounded: a request's own text can be 64 KiB
            return {"ok": False, "error": msg if len(msg) <= 500 else msg[:497] + "..."}

    def answer(req: Dict[str, Any]) -> Dict[str, Any]:
        cmd = req["cmd"]
        runs = {"controller": sup.cfg.controller.kind}  # what it runs, in every reply
        if cmd == "status":
            return {"ok": True, "status": sup.status()}
        if cmd == "arm":
            sup.arm()
            return {"ok": True, "state": sup.state.value, **runs}
        if cmd == "disarm":
            sup.disarm()
            # with swing_up.let_down the state stays ENGAGED until the pendulum rests
            down = {"letting_down": True} if sup.letting_down else {}
            return {"ok": True, "state": sup.state.value, **down, **runs}
        if cmd == "rest" and isinstance(sup, AgentSupervisor):  # an env's reset
            sup.rest()
            return {"ok": True, "state": sup.state.value, **runs}
        if cmd == "stop":
            sup.request_stop()
            return {"ok": True, "state": sup.state.value, **runs}
        if cmd == "get":
            key = req.get("key")
            if key is None:
                return {"ok": True, "value": sup.cfg.to_dict(), **runs}
            if not isinstance(key, str):
                return {"ok": False, "error": 'malformed request: "key" must be a string'}
            config.schema_node(key)  # a ConfigError naming the path if there is none
            return {"ok": True, "key": key, "value": config.get_path(sup.cfg, key), **runs}
        if cmd == "set":
            items = req.get("set")
            if not isinstance(items, list) or not all(isinstance(i, str) for i in items):
                return {
                    "ok": False,
                    "error": 'malformed request: "set" must be a list of "KEY.PATH=VALUE" strings',
                }
            changed = sup.set(items)
            return {"ok": True, "changed": changed, "controller": sup.cfg.controller.kind}
        if cmd == "sim":
            bad = simcmd.request_error(req)
            if bad:
                return {"ok": False, "error": bad}
            return {
                "ok": True,
                **sup.sim(
                    disturb=req.get("disturb"),
                    for_s=float(req.get("for_s", 0.1)),
                    state=req.get("state"),
                    stall_s=req.get("stall_s"),
                    hold=req.get("hold"),
                    release=bool(req.get("release", False)),
                ),
            }
        return {
            "ok": False,
            "error": f"unknown command {brief(cmd)}; known: status, arm, "
            "disarm, rest, stop, set, get, sim",
        }

    return handle


#: the signals that take the safe stop (as SIGTERM does): one list, shared
#: with the torque-writing commands (furuta_rt/runtime/safestop.py)
STOP_SIGNALS = safestop.STOP_SIGNALS


class Signals:
    """Every terminating or stopping signal (STOP_SIGNALS: SIGTERM, SIGINT,
    SIGHUP of a closed terminal, SIGQUIT, SIGUSR1, SIGTSTP, ...): stop cleanly,
    zero torque, the log flushed; a second SIGINT: zero torque and exit now."""

    def __init__(self, sup: Supervisor) -> None:
        self.sup = sup
        self.stop_requested = False
        self.signal_name: Optional[str] = None
        self.ints = 0
        self._handlers = safestop.StopSignals(self._on)

    def _on(self, signum: int) -> None:
        if signum == signal.SIGINT:
            self.ints += 1
            if self.ints >= 2:
                self.sup.emergency_off()
                os._exit(130)
        if not self.stop_requested:
            self.signal_name = safestop.signal_name(signum)
        self.stop_requested = True

    def restore(self) -> None:
        self._handlers.restore()


def serve(
    cfg: Config,
    *,
    mode: str,
    warn: Callable[[str], None] = lambda m: None,
    status_line: Optional[StatusLine] = None,
    keep_records: bool = False,
    notifier: Optional[Notifier] = None,
) -> Supervisor:
    """Run the supervisor until stopped; returns it (records, log path, events)."""
    run = mode == "run"
    warn = _quiet_on_error(warn)
    sup = AgentSupervisor(  # a Supervisor, with the action slot and rest
        cfg,
        auto_arm=run,
        stop_after_s=cfg.experiment.duration_s if run else None,
        disarm_after_s=0.0 if run else cfg.daemon.disarm_after_s,
        warn=warn,
        status=status_line,
        keep_records=keep_records,
    )
    notify = notifier or Notifier()
    say = log.info if not run else (lambda *a: None)
    server = ControlServer(dirs.socket_path(cfg), Access(cfg), handler(sup))
    say("control socket %s", server.path)
    signals = Signals(sup)
    period = cfg.daemon.supervise_period_s
    try:
        sup.start()
        say(
            "started: controller %s, backend %s, %s, run log %s",
            cfg.controller.kind,
            cfg.backend.kind,
            (sup.loop.rt_info or {}).get("policy", "?") if sup.loop else "?",
            sup.log_path,
        )
        say("state %s", sup.state.value)
        notify.send(READY=1, STATUS=f"{sup.state.value}, {cfg.controller.kind}")
        last_state: Any = (sup.state, False, False)
        watchdog = WatchdogGate(notify.watchdog_s / 4)
        stopping_sent = False
        while sup.state != State.STOPPED:
            server.poll(period)
            if signals.stop_requested and sup.state not in (State.STOPPING, State.STOPPED):
                sup.request_stop(reason=signals.signal_name)
            if sup.state == State.STOPPING and not stopping_sent:
                notify.send(STOPPING=1, STATUS="STOPPING")
                stopping_sent = True
            sup.cycle()
            shown = (sup.state, sup.stalled, sup.output_unknown)
            if shown != last_state:
                if sup.state != last_state[0]:
                    if sup.state == State.TRIPPED and not run:
                        log.warning(
                            "TRIPPED: %s (zero torque; `furuta-rt arm` to re-arm)", sup.trip_cause
                        )
                    else:
                        say("state %s -> %s", last_state[0].value, sup.state.value)
                if sup.stalled and not last_state[1]:
                    log.warning("STALLED: the real-time loop stopped ticking")
                if sup.output_unknown and not last_state[2]:
                    log.error("OUTPUT UNKNOWN: zero torque could not be written")
                last_state = shown
                extra = f" ({sup.trip_cause})" if sup.state == State.TRIPPED else ""
                extra += ", STALLED" if sup.stalled else ""
                extra += ", OUTPUT UNKNOWN" if sup.output_unknown else ""
                notify.send(STATUS=f"{sup.state.value}{extra}")
            if sup.loop is not None and watchdog.due(time.monotonic(), sup.loop.ticks):
                notify.send(WATCHDOG=1)
    except BaseException:
        sup.emergency_off()
        raise
    finally:
        signals.restore()
        server.close()
        if sup.state != State.STOPPED:
            sup.stop()
        say("stopped")
    return sup


def _quiet_on_error(warn: Callable[[str], None]) -> Callable[[str], None]:
    """A warning to a terminal that went away (SIGHUP) is lost, not fatal."""

    def w(msg: str) -> None:
        try:
            warn(msg)
        except (OSError, ValueError):
            pass

    return w
