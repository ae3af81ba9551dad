"""sd_notify without libsystemd: datagrams to $NOTIFY_SOCKET (sd_notify(3)).

Nothing happens when NOTIFY_SOCKET is unset (not started by systemd)."""

from __future__ import annotations

import os
import socket
from typing import Optional


class Notifier:
    def __init__(self, path: Optional[str] = None) -> None:
        self.path = path if path is not None else os.environ.get("NOTIFY_SOCKET", "")
        self._sock: Optional[socket.socket] = None
        if self.path:
            # never block the supervisor on a slow reader: a full queue drops
            self._sock = socket.socket(
                socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC | socket.SOCK_NONBLOCK
            )
        usec = os.environ.get("WATCHDOG_USEC", "")
        pid = os.environ.get("WATCHDOG_PID", "")
        self.watchdog_s = (
            int(usec) / 1e6 if usec.isdigit() and (not pid or pid == str(os.getpid())) else 0.0
        )

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def send(self, **fields: object) -> None:
        """send(READY=1, STATUS="...") -> "READY=1\\nSTATUS=..."."""
        if not self._sock:
            return
        msg = "\n".join(f"{k}={v}" for k, v in fields.items()).encode()
        addr = self.path
        if addr.startswith("@"):  # abstract namespace
            addr = "\0" + addr[1:]
        try:
            self._sock.sendto(msg, addr)
        except OSError:
            pass  # systemd gone or its queue full: nothing to wait for

    def close(self) -> None:
        if self._sock:
            self._sock.close()
            self._sock = None


class WatchdogGate:
    """WATCHDOG=1 only while the RT tick counter advances: ping at most every
    ``interval_s``, and only if the counter moved since the last ping, so a
    stuck RT thread lets systemd's WatchdogSec kill the service."""

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._next = 0.0
        self._ticks = -1

    def due(self, now: float, ticks: int) -> bool:
        if self.interval_s <= 0 or now < self._next:
            return False
        self._next = now + self.interval_s
        if ticks == self._ticks:
            return False
        self._ticks = ticks
        return True
