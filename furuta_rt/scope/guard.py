"""What the scope trusts (docs/safety.md, "who can read the scope").

* The ring: only a segment of the daemon's user is shown, by the rule
  every observer of the ring follows (``log dump --live``, the Foxglove
  server): :func:`furuta_rt.runtime.client.ring_owners`.  When the daemon's
  socket is there it must be trusted and the ring must belong to its
  owner; without a daemon, to root, this user or ``daemon.user``.  Anyone
  else could create the ring's name while no daemon runs and feed the page
  fake records.  The segment is held open by descriptor
  (:func:`~furuta_rt.runtime.client.open_ring`) and its size checked before
  every read (:func:`intact`): a segment truncated under the mapping (which
  would kill the scope with SIGBUS) is dropped, with the reason shown,
  instead of read.
* The WebSocket: the ``Host`` header must name the bound address (or, for
  a loopback bind, ``localhost``; for a bind to all interfaces, an address
  literal or this machine's name) with the scope's port, and an ``Origin``,
  if sent, must be that same ``http://host:port``.  A page of another site
  in the operator's browser (its Origin is that site) or a DNS-rebinding
  page (its Host is the attacker's name) is refused with 403.  A client
  that is not a browser sends no Origin and is allowed: it could read the
  port directly anyway.
"""

from __future__ import annotations

import ipaddress
import socket
from typing import Optional, Tuple
from urllib.parse import urlsplit

from furuta_rt.config.types import Config
from furuta_rt.core import Ring
from furuta_rt.runtime import client


def open_ring(name: str, cfg: Config) -> Tuple[Ring, int]:
    """The ring observed and a descriptor of its segment (for :func:`intact`):
    :func:`client.open_ring`, the observers' one rule.  NoDaemon if there is
    none; RingRefused if it is not the daemon's."""
    return client.open_ring(cfg, name)


def intact(fd: int, ring: Ring) -> bool:
    """The segment still holds every slot the mapping covers (checked before
    every read)."""
    return client.ring_intact(fd, ring)


# ---- the WebSocket's Origin and Host ---------------------------------------------------


def _split_host(value: str) -> Tuple[str, Optional[int]]:
    """``host[:port]`` or ``[v6]:port`` -> (host lower-case, port or None)."""
    v = value.strip().lower()
    if v.startswith("["):
        end = v.find("]")
        if end < 0:
            return "", None
        host, rest = v[1:end], v[end + 1 :]
        port = rest[1:] if rest.startswith(":") else ""
    else:
        host, _, port = v.partition(":")
    try:
        return host, int(port) if port else None
    except ValueError:
        return "", None


def _is_literal(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        return False


def host_ok(host_header: Optional[str], bind: str, port: int) -> bool:
    """The Host a browser sends for a page of this scope (see the module's doc)."""
    if not host_header:
        return False
    host, p = _split_host(host_header)
    if not host or (p if p is not None else 80) != port:
        return False
    b = bind.strip("[]").lower()
    loopback = b in ("localhost", "") or (_is_literal(b) and ipaddress.ip_address(b).is_loopback)
    if b in ("0.0.0.0", "::", ""):
        names = {socket.gethostname().lower(), socket.getfqdn().lower(), "localhost"}
        return _is_literal(host) or host in names
    if loopback:
        return host == "localhost" or (_is_literal(host) and ipaddress.ip_address(host).is_loopback)
    return host == b


def origin_ok(origin: Optional[str], host_header: Optional[str]) -> bool:
    """No Origin (not a browser), or the page's own ``http://Host``."""
    if origin is None:
        return True
    try:
        u = urlsplit(origin.strip())
    except ValueError:
        return False
    if u.scheme not in ("http", "https") or not u.netloc or not host_header:
        return False
    oh, op = _split_host(u.netloc)
    hh, hp = _split_host(host_header)
    default = 443 if u.scheme == "https" else 80
    return bool(oh) and oh == hh and (op or default) == (hp or 80)
