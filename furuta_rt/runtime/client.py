"""The client side of the control socket: one JSON request, one JSON reply."""

from __future__ import annotations

import errno
import json
import os
import socket
import struct
import time
from pathlib import Path
from typing import Any, Dict, Optional, Set, Tuple, Union

from furuta_rt import config
from furuta_rt.config.types import Config
from furuta_rt.core import RECORD_DTYPE, Ring
from furuta_rt.runtime import dirs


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


#: csrc/ring.h FR_RING_DATA_OFFSET: the header before the slots
RING_DATA_OFFSET = 256


class RingRefused(ClientError):
    """The segment is not the daemon's: the message names its owner."""


def ring_owners(target: Target) -> Tuple[Set[int], str]:
    """Whose log ring may be shown: the one rule of every observer (the
    scope, ``log dump --live``, the Foxglove server), with the words for a
    refusal.  Anyone else could create the ring's name while no daemon runs
    and feed fake records.

    * The control socket is there: it must be the daemon's user's
      (:func:`dirs.trusted_socket_owner`, else ClientError: nothing in the
      daemon's name can be trusted then) and the ring must be its owner's.
    * No socket (no daemon, or a ``run``, which serves none): root, this
      user or ``daemon.user`` (a ``daemon.user`` that names no user adds
      nobody), the users a socket may belong to."""
    cfg = target if not isinstance(target, Path) else config.defaults()
    owner = _trusted(socket_of(target), cfg)
    if owner is not None:
        return {owner}, f"the daemon's user (uid {owner}), the control socket's owner"
    out = {0, os.geteuid()}
    try:
        d = dirs.daemon_uid(cfg)
    except PermissionError:
        d = None
    if d is not None:
        out.add(d)
    uids = ", ".join(str(u) for u in sorted(out))
    return out, (
        f"the daemon's user: root, you or daemon.user (uid {uids}); no control socket "
        "says whose it should be"
    )


def open_ring(target: Target, name: str) -> Tuple[Ring, int]:
    """The daemon's log ring ``name``, mapped read-only (an observer), and a
    descriptor of its segment, held open for :func:`ring_intact`; opened
    only once its owner is one :func:`ring_owners` allows.  A ring that is
    not there is :class:`NoDaemon`; a refused one :class:`RingRefused`; a
    segment that is not a private ring CoreError (furuta_rt.core)."""
    owners, who = ring_owners(target)
    path = dirs.SHM_DIR / name.lstrip("/")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK)
    except FileNotFoundError:
        raise NoDaemon(f"the daemon's log ring {name} is not there: is it running?") from None
    except OSError as e:
        raise RingRefused(f"cannot open the log ring {path} ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if st.st_uid not in owners:
            raise RingRefused(
                f"refusing the log ring {name}: it belongs to uid {st.st_uid}, not to {who}; "
                "someone else may have made it to show fake records"
            )
        try:
            ring = Ring.open(name, consumer=False)
        except FileNotFoundError:
            raise NoDaemon(f"the daemon's log ring {name} is gone: did it stop?") from None
        if ring.owner_uid != st.st_uid or os.stat(path).st_ino != st.st_ino:
            raise RingRefused(f"the log ring {name} was replaced while it was opened")
        if not ring_intact(fd, ring):
            raise RingRefused(f"the log ring {name} is shorter than its header says")
        return ring, fd
    except BaseException:
        os.close(fd)
        raise


def ring_intact(fd: int, ring: Ring) -> bool:
    """The segment still holds every slot the mapping covers: one truncated
    under the mapping (by its owner) would kill the reader with SIGBUS."""
    need = RING_DATA_OFFSET + ring.capacity * RECORD_DTYPE.itemsize
    try:
        return os.fstat(fd).st_size >= need
    except OSError:
        return False


def observe_ring(target: Target, name: str) -> Ring:
    """:func:`open_ring` for a short look (``log dump --live``, ``--follow``):
    the descriptor is not kept."""
    ring, fd = open_ring(target, name)
    os.close(fd)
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
