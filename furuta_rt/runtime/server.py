"""A non-blocking JSON-line server on a Unix stream socket, with peer
credentials checked (SO_PEERCRED and the peer's supplementary groups).

A client sends one JSON object per line and gets one JSON object back; the
handler given to :class:`ControlServer` maps a request to its reply (and
turns the errors it expects into ``{"ok": false, "error": ...}`` itself); a
request that is not JSON, too large or whose handling raises gets an error
reply here.  Nothing here knows what the requests mean: the daemon
(:mod:`furuta_rt.runtime.daemon`) does.
"""

from __future__ import annotations

import grp
import json
import os
import pwd
import selectors
import socket
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Set

from furuta_rt.config.types import Config
from furuta_rt.runtime import dirs

MAX_REQUEST = 64 * 1024


class ServerError(RuntimeError):
    """The server cannot start; the message says what to do."""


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
        d = cfg.daemon
        # root may always (it could take the socket anyway), and so may the
        # daemon's own user
        self.uids = {0, os.getuid()} | _ids(list(d.allow_users), lambda n: pwd.getpwnam(n).pw_uid)
        self.gids = _ids(list(d.allow_groups), lambda n: grp.getgrnam(n).gr_gid)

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
    last_active: float = field(default_factory=time.monotonic)  # connected, or last request


class ControlServer:
    """Non-blocking throughout: a client that sends much or reads slowly
    costs the supervisor at most MAX_LINES_PER_POLL requests per poll, and is
    dropped once MAX_OUTPUT bytes of replies wait for it; nothing here waits
    on a client."""

    MAX_LINES_PER_POLL = 16
    MAX_OUTPUT = 1 << 20
    MAX_CLIENTS = 64
    #: a client that sends no complete request for this long is closed
    IDLE_TIMEOUT_S = 10.0
    #: when MAX_CLIENTS are connected, an authorised client evicts one idle this
    #: long; if none is, up to HARD_MAX_CLIENTS are served at once
    EVICT_IDLE_S = 0.5
    HARD_MAX_CLIENTS = 4 * MAX_CLIENTS
    #: connections taken from the backlog per poll (listen's backlog is SOMAXCONN)
    MAX_ACCEPTS_PER_POLL = 64

    def __init__(
        self, path: Path, access: Access, handle: Callable[[Dict[str, Any]], Dict[str, Any]]
    ) -> None:
        self.path = path
        self.access = access
        self.handle = handle
        self.sel = selectors.DefaultSelector()
        try:
            dirs.ensure_private_dir(path.parent)
        except PermissionError as e:
            raise ServerError(f"control socket directory: {e}") from None
        self._claim(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        old = os.umask(0o117)  # the socket file is created 0660
        try:
            self.sock.bind(str(path))
        finally:
            os.umask(old)
        os.chmod(path, 0o660)
        self.sock.listen(socket.SOMAXCONN)
        self.sock.setblocking(False)
        self.sel.register(self.sock, selectors.EVENT_READ, None)
        self.conns: Dict[socket.socket, Conn] = {}
        self.dropped_slow = 0
        self.dropped_idle = 0
        self.evicted = 0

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
        raise ServerError(
            f"another furuta-rt daemon answers on {path}; stop it first "
            "(`furuta-rt stop --config ...`)"
        )

    def poll(self, timeout: float) -> None:
        # a client with complete requests still waiting is served without waiting
        if any(
            b"\n" in c.inbuf and not c.outbuf and not c.close_when_sent for c in self.conns.values()
        ):
            timeout = 0.0
        for key, events in self.sel.select(timeout):
            if key.fileobj is self.sock:
                for _ in range(self.MAX_ACCEPTS_PER_POLL):
                    if not self._accept():
                        break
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
            if now - c.last_active > self.IDLE_TIMEOUT_S and b"\n" not in c.inbuf and not c.outbuf:
                self.dropped_idle += 1  # it holds a slot and asks nothing
                self._drop(c)
                continue
            self._serve(c)

    def _accept(self) -> bool:
        """One connection from the backlog; False when there was none."""
        try:
            sock, _ = self.sock.accept()
        except OSError:
            return False
        sock.setblocking(False)
        c = Conn(sock)
        try:
            peer = peer_of(sock)
        except OSError:
            sock.close()
            return True
        allowed = self.access.allows(peer)
        if not allowed and len(self.conns) >= 2 * self.MAX_CLIENTS:
            sock.close()  # a flood of refused peers: not even answered
            return True
        active = [o for o in self.conns.values() if not o.close_when_sent]  # not leaving
        if allowed and len(active) >= self.MAX_CLIENTS:
            # an authorised client is always served: the connection that has
            # asked nothing for the longest makes room, if it has been idle a
            # while; clients that all just connected share a few more slots
            now = time.monotonic()
            idle = [o for o in active if not o.outbuf and now - o.last_active > self.EVICT_IDLE_S]
            for victim in sorted(idle, key=lambda o: o.last_active):
                if self._idle_indeed(victim):
                    self.evicted += 1
                    self._drop(victim)
                    active.remove(victim)
                    break
                if victim.sock not in self.conns or victim.close_when_sent:
                    active.remove(victim)  # it left, or was answered for good:
                    if len(active) < self.MAX_CLIENTS:
                        break  # that made the room
        self.conns[sock] = c
        self.sel.register(sock, selectors.EVENT_READ)
        if not allowed:
            self._queue(
                c,
                {
                    "ok": False,
                    "error": f"permission denied for uid {peer.uid} "
                    f"gid {peer.gid}: not in daemon.allow_users / allow_groups",
                },
                close=True,
            )
        elif len(active) >= self.HARD_MAX_CLIENTS:
            self._queue(
                c,
                {
                    "ok": False,
                    "error": f"too many clients (more than "
                    f"{self.HARD_MAX_CLIENTS} active at once); retry later",
                },
                close=True,
            )
        return True

    def _idle_indeed(self, c: Conn) -> bool:
        """Idle as the server saw it; is it still, once what the client sent
        and this server has not read yet is read?  (A busy server reads late:
        closing a connection whose request waits unread resets its client.)
        A complete request found is answered now."""
        self._recv(c)
        if c.sock not in self.conns or c.close_when_sent:
            return False  # gone, or refused ("too large") and answered
        if b"\n" in c.inbuf or c.read_closed:
            self._serve(c)
            return False
        return True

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
        if len(c.inbuf) > MAX_REQUEST and b"\n" not in c.inbuf[: MAX_REQUEST + 1]:
            self._queue(
                c,
                {"ok": False, "error": f"request too large (over {MAX_REQUEST} bytes)"},
                close=True,
            )

    def _serve(self, c: Conn) -> None:
        """Answer up to MAX_LINES_PER_POLL complete requests, not while the
        client has not read the previous replies (it reads too slowly)."""
        n = 0
        while (
            not c.close_when_sent
            and b"\n" in c.inbuf
            and n < self.MAX_LINES_PER_POLL
            and len(c.outbuf) < MAX_REQUEST
        ):
            line, c.inbuf = c.inbuf.split(b"\n", 1)
            c.last_active = time.monotonic()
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
        except Exception as e:  # a bad request never takes the daemon down
            msg = f"request failed: {type(e).__name__}: {e}"
            return {"ok": False, "error": msg if len(msg) <= 500 else msg[:497] + "..."}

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
        want = (0 if c.read_closed else selectors.EVENT_READ) | (
            selectors.EVENT_WRITE if c.outbuf else 0
        )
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
