"""The process around the supervisor: the control socket, signals, sd_notify.

``furuta-rt run`` (foreground experiment: arms by itself once the catch
window holds, stops after ``experiment.duration_s``) and ``furuta-rt
daemon`` (service: waits for ``arm``) are both :func:`serve`.

The control socket is a Unix stream socket, mode 0660, in the runtime
directory.  A client sends one JSON object per line and gets one JSON
object back: ``{"cmd": "status" | "arm" | "disarm" | "stop" | "set",
"set": ["KEY.PATH=VALUE", ...]}`` -> ``{"ok": true, ...}`` or
``{"ok": false, "error": "..."}``.  The peer's credentials (SO_PEERCRED)
are checked against the daemon's own user, ``daemon.allow_users`` and
``daemon.allow_groups``; a malformed request gets an error reply and never
reaches the loop.
"""
from __future__ import annotations

import grp
import json
import os
import pwd
import selectors
import signal
import socket
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Set

from . import config, dirs
from .notify import Notifier, WatchdogGate
from .realtime import StatusLine
from .supervisor import State, Supervisor, SupervisorError

Config = Dict[str, Any]
MAX_REQUEST = 64 * 1024


class DaemonError(RuntimeError):
    """The daemon cannot start; the message says what to do."""


# ---- peer credentials -------------------------------------------------------


@dataclass(frozen=True)
class Peer:
    pid: int
    uid: int
    gid: int
    groups: frozenset = field(default_factory=frozenset)


def peer_of(conn: socket.socket) -> Peer:
    raw = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    pid, uid, gid = struct.unpack("3i", raw)
    groups: Set[int] = set()
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("Groups:"):
                groups = {int(g) for g in line.split()[1:]}
    except OSError:
        pass
    return Peer(pid, uid, gid, frozenset(groups))


def _ids(names: List[str], lookup: Callable[[str], int]) -> Set[int]:
    out: Set[int] = set()
    for n in names:
        if n.isdigit():
            out.add(int(n))
        else:
            try:
                out.add(lookup(n))
            except KeyError:
                pass  # an unknown name allows nobody; `check` reports it
    return out


class Access:
    """Who may use the control socket."""

    def __init__(self, cfg: Config) -> None:
        d = cfg["daemon"]
        # root may always (it could take the socket anyway), and so may the
        # daemon's own user
        self.uids = {0, os.getuid()} | _ids(d["allow_users"], lambda n: pwd.getpwnam(n).pw_uid)
        self.gids = _ids(d["allow_groups"], lambda n: grp.getgrnam(n).gr_gid)

    def allows(self, peer: Peer) -> bool:
        if peer.uid in self.uids:
            return True
        return bool(({peer.gid} | set(peer.groups)) & self.gids)


# ---- the server ---------------------------------------------------------------


@dataclass
class Conn:
    """One client: what it sent that is not handled yet, what it is owed."""

    sock: socket.socket
    inbuf: bytes = b""
    outbuf: bytes = b""
    close_when_sent: bool = False
    read_closed: bool = False  # the client shut its side: answer what it sent, then close
    linger_until: float = 0.0  # refused and answered: read and discard until EOF or then
    events: int = selectors.EVENT_READ  # what the selector watches (0: not registered)


class ControlServer:
    """Non-blocking throughout: a client that sends much or reads slowly
    costs the supervisor at most MAX_LINES_PER_POLL requests per poll, and is
    dropped once MAX_OUTPUT bytes of replies wait for it; nothing here waits
    on a client."""

    MAX_LINES_PER_POLL = 16
    MAX_OUTPUT = 1 << 20
    MAX_CLIENTS = 64

    def __init__(self, path: Path, access: Access, handle: Callable[[Dict[str, Any]], Dict[str, Any]]) -> None:
        self.path = path
        self.access = access
        self.handle = handle
        self.sel = selectors.DefaultSelector()
        try:
            dirs.ensure_private_dir(path.parent)
        except PermissionError as e:
            raise DaemonError(f"control socket directory: {e}") from None
        self._claim(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        old = os.umask(0o117)  # the socket file is created 0660
        try:
            self.sock.bind(str(path))
        finally:
            os.umask(old)
        os.chmod(path, 0o660)
        self.sock.listen(8)
        self.sock.setblocking(False)
        self.sel.register(self.sock, selectors.EVENT_READ, None)
        self.conns: Dict[socket.socket, Conn] = {}
        self.dropped_slow = 0

    @staticmethod
    def _claim(path: Path) -> None:
        """Refuse a live daemon's socket; remove a stale one."""
        if not path.exists():
            return
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(str(path))
        except OSError:
            path.unlink()  # nobody listens: left by a crash
            return
        finally:
            probe.close()
        raise DaemonError(f"another furuta-rt daemon answers on {path}; stop it first "
                          "(`furuta-rt stop --config ...`)")

    def poll(self, timeout: float) -> None:
        # a client with complete requests still waiting is served without waiting
        if any(b"\n" in c.inbuf and not c.outbuf and not c.close_when_sent
               for c in self.conns.values()):
            timeout = 0.0
        for key, events in self.sel.select(timeout):
            if key.fileobj is self.sock:
                self._accept()
                continue
            c = self.conns.get(key.fileobj)  # type: ignore[call-overload]
            if c is None:
                continue
            if events & selectors.EVENT_WRITE:
                self._send(c)
            if events & selectors.EVENT_READ and c.sock in self.conns:
                self._recv(c)
        now = time.monotonic()
        for c in list(self.conns.values()):
            if c.linger_until and now > c.linger_until:
                self._drop(c)
                continue
            self._serve(c)

    def _accept(self) -> None:
        try:
            sock, _ = self.sock.accept()
        except OSError:
            return
        sock.setblocking(False)
        c = Conn(sock)
        self.conns[sock] = c
        self.sel.register(sock, selectors.EVENT_READ)
        if len(self.conns) > self.MAX_CLIENTS:
            self._queue(c, {"ok": False, "error": f"too many clients (more than "
                            f"{self.MAX_CLIENTS}); retry later"}, close=True)
            return
        try:
            peer = peer_of(sock)
        except OSError:
            self._drop(c)
            return
        if not self.access.allows(peer):
            self._queue(c, {"ok": False, "error": f"permission denied for uid {peer.uid} "
                            f"gid {peer.gid}: not in daemon.allow_users / allow_groups"},
                        close=True)

    def _recv(self, c: Conn) -> None:
        try:
            data = c.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            c.read_closed = True  # half-closed (or gone): what it sent is still answered
            self._settle(c)
            return
        if c.close_when_sent:
            return  # refused: what it sends is read and ignored
        c.inbuf += data
        if len(c.inbuf) > 4 * MAX_REQUEST:  # far more pipelined than it lets us answer
            self.dropped_slow += 1
            self._drop(c)
            return
        if len(c.inbuf) > MAX_REQUEST and b"\n" not in c.inbuf[:MAX_REQUEST + 1]:
            self._queue(c, {"ok": False, "error": f"request too large (over {MAX_REQUEST} "
                            "bytes)"}, close=True)

    def _serve(self, c: Conn) -> None:
        """Answer up to MAX_LINES_PER_POLL complete requests, not while the
        client has not read the previous replies (it reads too slowly)."""
        n = 0
        while (not c.close_when_sent and b"\n" in c.inbuf and n < self.MAX_LINES_PER_POLL
               and len(c.outbuf) < MAX_REQUEST):
            line, c.inbuf = c.inbuf.split(b"\n", 1)
            self._queue(c, self._dispatch(line))
            if c.sock not in self.conns:
                return
            n += 1
        self._settle(c)

    def _dispatch(self, line: bytes) -> Dict[str, Any]:
        try:
            req = json.loads(line)
        except ValueError:
            return {"ok": False, "error": "malformed request: not JSON"}
        except RecursionError:
            return {"ok": False, "error": "malformed request: nested too deeply"}
        if not isinstance(req, dict) or not isinstance(req.get("cmd"), str):
            return {"ok": False, "error": 'malformed request: expected {"cmd": "..."}'}
        try:
            return self.handle(req)
        except (SupervisorError, config.ConfigError, ValueError, TypeError) as e:
            return {"ok": False, "error": str(e)}
        except Exception as e:  # a bad request never takes the daemon down
            return {"ok": False, "error": f"request failed: {type(e).__name__}: {e}"}

    def _queue(self, c: Conn, obj: Dict[str, Any], close: bool = False) -> None:
        try:
            data = json.dumps(obj).encode() + b"\n"
        except (TypeError, ValueError) as e:
            data = json.dumps({"ok": False, "error": f"reply not encodable: {e}"}).encode() + b"\n"
        c.outbuf += data
        c.close_when_sent = c.close_when_sent or close
        if len(c.outbuf) > self.MAX_OUTPUT:
            self.dropped_slow += 1  # it does not read its replies
            self._drop(c)
            return
        self._send(c)

    def _send(self, c: Conn) -> None:
        if c.outbuf:
            try:
                sent = c.sock.send(c.outbuf)
                c.outbuf = c.outbuf[sent:]
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._drop(c)
                return
        self._settle(c)

    def _settle(self, c: Conn) -> None:
        """Close a finished connection; watch a live one for what it needs."""
        if c.sock not in self.conns:
            return
        if c.close_when_sent and not c.outbuf and not c.read_closed:
            # answered a refusal: shut our side, read (and drop) what the
            # client still sends until it closes, so that its write of the
            # request it had under way does not fail with EPIPE
            if not c.linger_until:
                c.linger_until = time.monotonic() + 1.0
                try:
                    c.sock.shutdown(socket.SHUT_WR)
                except OSError:
                    self._drop(c)
                    return
        else:
            done_reading = c.close_when_sent or (c.read_closed and b"\n" not in c.inbuf)
            if done_reading and not c.outbuf:
                self._drop(c)
                return
        want = ((0 if c.read_closed else selectors.EVENT_READ)
                | (selectors.EVENT_WRITE if c.outbuf else 0))
        if want == c.events:
            return
        if c.events and want:
            self.sel.modify(c.sock, want)
        elif want:
            self.sel.register(c.sock, want)
        else:
            self.sel.unregister(c.sock)  # half-closed, requests waiting to be served
        c.events = want

    def _drop(self, c: Conn) -> None:
        if self.conns.pop(c.sock, None) is None:
            return
        if c.events:
            self.sel.unregister(c.sock)
        c.sock.close()

    def close(self) -> None:
        for c in list(self.conns.values()):
            self._drop(c)
        self.sel.unregister(self.sock)
        self.sock.close()
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


# ---- serve ----------------------------------------------------------------------


def handler(sup: Supervisor) -> Callable[[Dict[str, Any]], Dict[str, Any]]:
    def handle(req: Dict[str, Any]) -> Dict[str, Any]:
        cmd = req["cmd"]
        if cmd == "status":
            return {"ok": True, "status": sup.status()}
        if cmd == "arm":
            sup.arm()
            return {"ok": True, "state": sup.state.value}
        if cmd == "disarm":
            sup.disarm()
            return {"ok": True, "state": sup.state.value}
        if cmd == "stop":
            sup.request_stop()
            return {"ok": True, "state": sup.state.value}
        if cmd == "set":
            items = req.get("set")
            if not isinstance(items, list) or not all(isinstance(i, str) for i in items):
                return {"ok": False, "error": 'malformed request: "set" must be a list of '
                        '"KEY.PATH=VALUE" strings'}
            changed = sup.set(items)
            return {"ok": True, "changed": changed}
        if cmd == "sim":
            return {"ok": True, **sup.sim(disturb=req.get("disturb"), for_s=float(req.get("for_s", 0.1)),
                                          state=req.get("state"), stall_s=req.get("stall_s"))}
        return {"ok": False, "error": f"unknown command {cmd!r}; known: status, arm, disarm, "
                "stop, set, sim"}

    return handle


class Signals:
    """SIGTERM/SIGINT: stop cleanly; a second SIGINT: zero torque and exit now."""

    def __init__(self, sup: Supervisor) -> None:
        self.sup = sup
        self.stop_requested = False
        self.ints = 0
        self._old = {s: signal.signal(s, self._on) for s in (signal.SIGTERM, signal.SIGINT)}

    def _on(self, signum: int, frame: Any) -> None:
        if signum == signal.SIGINT:
            self.ints += 1
            if self.ints >= 2:
                self.sup.emergency_off()
                os._exit(130)
        self.stop_requested = True

    def restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def serve(cfg: Config, *, mode: str, warn: Callable[[str], None] = lambda m: None,
          status_line: Optional[StatusLine] = None, keep_records: bool = False,
          notifier: Optional[Notifier] = None) -> Supervisor:
    """Run the supervisor until stopped; returns it (records, log path, events)."""
    run = mode == "run"
    sup = Supervisor(cfg, auto_arm=run,
                     stop_after_s=cfg["experiment"]["duration_s"] if run else None,
                     disarm_after_s=0.0 if run else cfg["daemon"]["disarm_after_s"],
                     warn=warn, status=status_line, keep_records=keep_records)
    notify = notifier or Notifier()
    server = ControlServer(dirs.socket_path(cfg), Access(cfg), handler(sup))
    signals = Signals(sup)
    period = cfg["daemon"]["supervise_period_s"]
    try:
        sup.start()
        notify.send(READY=1, STATUS=f"{sup.state.value}, {cfg['controller']['kind']}")
        last_state = sup.state
        watchdog = WatchdogGate(notify.watchdog_s / 4)
        stopping_sent = False
        while sup.state != State.STOPPED:
            server.poll(period)
            if signals.stop_requested and sup.state != State.STOPPING:
                sup.request_stop()
            if sup.state == State.STOPPING and not stopping_sent:
                notify.send(STOPPING=1, STATUS="STOPPING")
                stopping_sent = True
            sup.cycle()
            if sup.state != last_state:
                last_state = sup.state
                extra = f" ({sup.trip_cause})" if sup.state == State.TRIPPED else ""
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
    return sup

