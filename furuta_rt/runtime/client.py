"""The client side of the control socket: one JSON request, one JSON reply."""
from __future__ import annotations

import json
import socket
from pathlib import Path
from typing import Any, Dict, Optional, Union

from furuta_rt.core import Ring
from furuta_rt.runtime import dirs

Config = Dict[str, Any]


class ClientError(RuntimeError):
    """The daemon could not be reached or refused; the message says what to do."""


#: where a client finds the daemon: its config, or the socket's path
Target = Union[Config, Path]


def socket_of(target: Target) -> Path:
    return target if isinstance(target, Path) else dirs.socket_path(target)


def request(target: Target, cmd: str, timeout_s: float = 5.0, **fields: Any) -> Dict[str, Any]:
    return request_at(socket_of(target), {"cmd": cmd, **fields}, timeout_s)


def request_at(path: Path, req: Dict[str, Any], timeout_s: float = 5.0) -> Dict[str, Any]:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout_s)
    try:
        s.connect(str(path))
    except (FileNotFoundError, ConnectionRefusedError):
        raise ClientError(f"no furuta-rt daemon at {path}: is it running "
                          "(`furuta-rt daemon --config FILE`)? Give its socket with --socket PATH, "
                          "or the daemon's --config") from None
    except PermissionError:
        raise ClientError(f"permission denied on {path}: join the daemon's group, or add your "
                          "user to daemon.allow_users") from None
    except OSError as e:  # not a socket, a path too long for AF_UNIX, ...
        s.close()
        raise ClientError(f"cannot reach a daemon at {path}: {e.strerror or e}") from None
    try:
        s.sendall(json.dumps(req).encode() + b"\n")
        buf = b""
        while not buf.endswith(b"\n"):
            chunk = s.recv(65536)
            if not chunk:
                break
            buf += chunk
    except socket.timeout:
        raise ClientError(f"the daemon at {path} did not answer within {timeout_s:g} s") from None
    finally:
        s.close()
    if not buf:
        raise ClientError(f"the daemon at {path} closed the connection without an answer")
    try:
        reply = json.loads(buf)
    except ValueError:
        reply = None
    if not isinstance(reply, dict):
        raise ClientError(f"{path} answered something that is not a furuta-rt reply: is it "
                          "a furuta-rt daemon's socket?")
    if not reply.get("ok"):
        raise ClientError(reply.get("error", "the daemon refused"))
    return reply


def status(target: Target) -> Dict[str, Any]:
    return request(target, "status")["status"]


def live_records(cfg: Target, seconds: float, poll_s: float = 0.02,
                 ring_name: Optional[str] = None):
    """Observe the running daemon's ring for ``seconds`` without consuming:
    yields (records, lost) chunks."""
    import time


    name = ring_name or status(cfg)["ring"]
    try:
        ring = Ring.open(name, consumer=False)
    except FileNotFoundError:
        raise ClientError(f"the daemon's log ring {name} is gone: did it stop?") from None
    seen = ring.write_count
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(poll_s)
        recs, seen, lost = ring.peek_since(seen)
        if len(recs) or lost:
            yield recs, lost
