"""``--scheduler`` checked before Dask is asked (issue 21, item 8).

Dask's client applies its ``timeout`` to the connect but not to every step
after it: a listener that accepts and never answers held the command past
200 s, and an address Dask cannot parse left a half-made client whose
finaliser printed an "Exception ignored" traceback seconds later.  So the
address is parsed here (``tcp://HOST:PORT`` only: ``tls://`` needs
certificates this command has no options for, ``ucx://`` a UCX build;
both are messages, not TypeErrors), and the scheduler is probed with a
plain socket first: it must accept within the timeout and send the first
bytes of Dask's handshake (a scheduler writes its own as soon as it
accepts) within what is left of it.  Only then is the Dask client made.
"""

from __future__ import annotations

import ipaddress
import re
import socket
import time
from typing import Tuple


class AddressError(ValueError):
    """The address is not one this command can use; the message says why."""


_HOSTPORT = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):([0-9]{1,5})$")


def parse(address: str) -> Tuple[str, int]:
    """``tcp://HOST:PORT`` (or ``HOST:PORT``) -> (host, port)."""
    a = address.strip()
    scheme, sep, rest = a.partition("://")
    if not sep:
        scheme, rest = "tcp", a
    scheme = scheme.lower()
    if scheme in ("tls", "wss", "ws"):
        raise AddressError(
            f"--scheduler {address}: {scheme}:// needs a TLS security configuration, "
            "which furuta-rt sweep does not take; use tcp://HOST:PORT (through an ssh "
            "tunnel or a private network)"
        )
    if scheme == "ucx":
        raise AddressError(
            f"--scheduler {address}: ucx:// needs Dask built with UCX; use tcp://HOST:PORT"
        )
    if scheme != "tcp":
        raise AddressError(
            f"--scheduler {address}: unknown scheme {scheme}://; give tcp://HOST:PORT"
        )
    m = _HOSTPORT.match(rest)
    if not m:
        raise AddressError(f"--scheduler {address}: not HOST:PORT; give tcp://HOST:PORT")
    host, port = m.group(1).strip("[]"), int(m.group(2))
    if not 1 <= port <= 65535:
        raise AddressError(f"--scheduler {address}: port {port}; allowed 1..65535")
    if ":" in host:
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            raise AddressError(f"--scheduler {address}: {host} is not an IPv6 address") from None
    return host, port


def probe(address: str, timeout_s: float) -> None:
    """Connect and wait for the scheduler's first bytes, all within
    timeout_s; an AddressError (or OSError/TimeoutError, which the caller
    words) otherwise."""
    host, port = parse(address)
    deadline = time.monotonic() + timeout_s
    with socket.create_connection((host, port), timeout=timeout_s) as s:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError("connected, but no time left for the handshake")
        s.settimeout(left)
        try:
            data = s.recv(1)
        except socket.timeout:
            raise TimeoutError(
                f"{host}:{port} accepts connections but sent no Dask handshake "
                f"within {timeout_s:g} s: is it a Dask scheduler?"
            ) from None
        if not data:
            raise ConnectionError(f"{host}:{port} closed the connection without a handshake")
