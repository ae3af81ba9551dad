"""The client side of the control socket: one JSON request, one JSON reply."""

from __future__ import annotations

import errno
import json
import os
import socket
import struct
import time
from pathlib import Path
from typing import Any, Dict, Optional, Union

from furuta_rt import config
from furuta_rt.core import Ring
from furuta_rt.runtime import dirs

Config = Dict[str, Any]


class ClientError(RuntimeError):
    """The daemon could not be reached or refused; the message says what to do."""


class NoDaemon(ClientError):
    """No run to observe: its log ring is not there (not started yet, or stopped)."""


#: where a client finds the daemon: its config, or the socket's path
Target = Union[Config, Path]
#: a full listen backlog (EAGAIN on connect) is retried this long
BACKLOG_RETRY_S = 2.0


def socket_of(target: Target) -> Path:
    return target if isinstance(target, Path) else dirs.socket_path(target)


def request(target: Target, cmd: str, timeout_s: float = 5.0, **fields: Any) -> Dict[str, Any]:
    """One request to the daemon; its socket must belong to a user the
    config trusts (daemon.user, root or this user; with only a socket path,
    the defaults')."""
    path = socket_of(target)
    owner = _trusted(path, target if not isinstance(target, Path) else config.defaults())
    return request_at(path, {"cmd": cmd, **fields}, timeout_s, owner=owner)


def _trusted(path: Path, cfg: Config) -> Optional[int]:
    """The socket's owner once it is known to be the daemon's user (None:
    no socket, the connect says so)."""
    try:
        return dirs.trusted_socket_owner(path, cfg)
    except FileNotFoundError:
        return None
    except PermissionError as e:
        raise ClientError(f"refusing to talk to {path}: {e}") from None


def _connect(s: socket.socket, path: Path, retry_s: float) -> None:
    """connect, retrying briefly while the daemon's backlog is full."""
    end = time.monotonic() + retry_s
    delay = 0.005
    while True:
        try:
            s.connect(str(path))
            return
        except (BlockingIOError, InterruptedError) as e:
            if e.errno not in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EINTR, None):
                raise
            if time.monotonic() >= end:
                raise ClientError(
                    f"the daemon at {path} accepts no connection (its backlog "
                    f"stayed full for {retry_s:g} s): it is overloaded, or many "
                    "clients connect at once; retry"
                ) from None
            time.sleep(delay)
            delay = min(delay * 2, 0.1)


def request_at(
    path: Path, req: Dict[str, Any], timeout_s: float = 5.0, owner: Optional[int] = None
) -> Dict[str, Any]:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout_s)
    try:
        _connect(s, path, BACKLOG_RETRY_S)
    except ClientError:
        s.close()
        raise
    except (FileNotFoundError, ConnectionRefusedError):
        s.close()
        raise ClientError(
            f"no furuta-rt daemon at {path}: is it running "
            "(`furuta-rt daemon --config FILE`)? Give its socket with --socket PATH, "
            "or the daemon's --config"
        ) from None
    except PermissionError:
        s.close()
        raise ClientError(
            f"permission denied on {path}: join the daemon's group, or add your "
            "user to daemon.allow_users"
        ) from None
    except OSError as e:  # not a socket, a path too long for AF_UNIX, ...
        s.close()
        raise ClientError(f"cannot reach a daemon at {path}: {e.strerror or e}") from None
    try:
        if owner is not None:  # the socket we checked is the one we reached
            raw = s.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
            peer_uid = struct.unpack("3i", raw)[1]
            if peer_uid != owner:
                raise ClientError(
                    f"refusing to talk to {path}: the process answering runs as "
                    f"uid {peer_uid}, not as the socket's owner uid {owner}"
                )
        s.sendall(json.dumps(req).encode() + b"\n")
        buf = b""
        while not buf.endswith(b"\n"):
            chunk = s.recv(65536)
            if not chunk:
                break
            buf += chunk
    except socket.timeout:
        raise ClientError(f"the daemon at {path} did not answer within {timeout_s:g} s") from None
    except OSError as e:
        raise ClientError(
            f"the connection to the daemon at {path} failed: {e.strerror or e}"
        ) from None
    finally:
        s.close()
    if not buf:
        raise ClientError(f"the daemon at {path} closed the connection without an answer")
    try:
        reply = json.loads(buf)
    except ValueError:
        reply = None
    if not isinstance(reply, dict):
        raise ClientError(
            f"{path} answered something that is not a furuta-rt reply: is it "
            "a furuta-rt daemon's socket?"
        )
    if not reply.get("ok"):
        raise ClientError(reply.get("error", "the daemon refused"))
    return reply


def status(target: Target) -> Dict[str, Any]:
    return request(target, "status")["status"]


def observe_ring(target: Target, name: str) -> Ring:
    """The daemon's log ring ``name``, mapped read-only (an observer), once
    it is known to be the daemon's, or another user may have put a ring of
    made-up records under that name: its owner must be the control socket's
    (the socket itself belonging to the daemon's user, :func:`_trusted`);
    with no socket (a ``run``, which serves none) root, this user or
    ``daemon.user``, the users a socket may belong to.  A ring that is not
    there is :class:`NoDaemon`; a refused one :class:`ClientError`; a segment
    that is not a private ring CoreError (furuta_rt.core)."""
    cfg = target if not isinstance(target, Path) else config.defaults()
    owner = _trusted(socket_of(target), cfg)
    try:
        ring = Ring.open(name, consumer=False)
    except FileNotFoundError:
        raise NoDaemon(f"the daemon's log ring {name} is gone: did it stop?") from None
    if owner is not None and ring.owner_uid != owner:
        raise ClientError(
            f"refusing the log ring {name}: it belongs to uid {ring.owner_uid}, "
            f"not to the daemon's user (uid {owner})"
        )
    if owner is None and ring.owner_uid not in (0, os.geteuid(), dirs.daemon_uid(cfg)):
        raise ClientError(
            f"refusing the log ring {name}: it belongs to uid {ring.owner_uid}, not to "
            "root, you or daemon.user (and no control socket says whose it should be)"
        )
    return ring


def live_records(
    cfg: Target, seconds: float, poll_s: float = 0.02, ring_name: Optional[str] = None
):
    """Observe the running daemon's ring for ``seconds`` without consuming:
    yields (records, lost) chunks."""
    name = ring_name or status(cfg)["ring"]
    ring = observe_ring(cfg, name)
    seen = ring.write_count
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(poll_s)
        recs, seen, lost = ring.peek_since(seen)
        if len(recs) or lost:
            yield recs, lost
