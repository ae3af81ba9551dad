"""The running daemon's ring, live in Foxglove: a WebSocket server speaking
Foxglove's protocol (foxglove.websocket.v1) through the official
``foxglove-sdk`` (the ``[foxglove]`` extra).

* The records come from the daemon's log ring opened as an *observer*
  (read-only mapping, never committing), polled every ``poll_s`` as the scope
  and ``log dump --live --follow`` do, and only once the ring is known to be
  the daemon's (its owner is the trusted control socket's, or with no socket
  root, this user or ``daemon.user``: the observers' one rule,
  :func:`furuta_rt.runtime.client.ring_owners`; a refused ring is reported
  through ``warn`` and never served): the daemon's drain, and so its log and
  its ring-drop count, are untouched; records the ring overwrote before they
  were read are counted (``lost``), never invented.  As in the scope, the
  segment is held open by descriptor and its size checked before every
  read: one truncated under the mapping (which would kill the server with
  SIGBUS) is dropped, said through ``warn``, instead of read.
* The channels and schemas are those of the MCAP export
  (:data:`furuta_rt.runtime.exports.MCAP_GROUPS`: /arm, /pendulum, /torque,
  /loop, /events), built by the same code (``exports.mcap_values``), so one
  layout (docs/foxglove-layout.json) works live and on ``log dump --format
  mcap`` files.  Message time: a fixed origin plus ``tick * period_s``, as in
  the file (the origin is the wall clock at the first record seen minus its
  tick's time).  /events carries what the records' flags show (engage, trip
  with its cause, params, caught, fell, rested): the daemon's own events are
  in its log, not in the ring.
* Read-only: no capability is advertised (no client publishing, no
  parameters, no services), so a client can only subscribe.  Loopback by
  default.  What a client sends beyond the protocol is the SDK's to refuse;
  it never reaches this process's ring or the daemon.
* Messages are built only for channels a client subscribed to.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import time
from typing import Any, Callable, Dict, List, Optional, Sequence

import numpy as np

from furuta_rt.config.types import Config
from furuta_rt.core import CoreError, Ring, lib, records, trip_name
from furuta_rt.runtime import client, dirs, exports

#: what a flag bit in a record says happened, for /events
FLAG_EVENTS = (
    ("FR_RECF_ENGAGED", "engage"),
    ("FR_RECF_TRIPPED", "trip"),
    ("FR_RECF_PARAMS", "params"),
    ("FR_RECF_CAUGHT", "caught"),
    ("FR_RECF_FELL", "fell"),
    ("FR_RECF_RESTED", "rested"),
)


BACKLOG = 10_000


class FoxgloveError(Exception):
    """The server could not start (port in use, the SDK missing); says what to do."""


def _sdk() -> Any:
    try:
        import foxglove
    except ImportError:
        raise FoxgloveError(
            "the live Foxglove stream needs the foxglove-sdk package: "
            "pip install 'furuta-rt[foxglove]'"
        ) from None
    return foxglove


def _tokens(col: np.ndarray) -> List[str]:
    """A column as JSON value tokens, by one C-speed json.dumps of the whole
    column (floats as repr: every digit kept; non-finite as null, as the
    MCAP file has them)."""
    text = json.dumps(col.tolist())[1:-1]
    toks = text.split(", ") if text else []
    if col.dtype.kind == "f":
        for i in np.nonzero(~np.isfinite(col))[0].tolist():
            toks[i] = "null"
    return toks


def encode_rows(vals: Dict[str, np.ndarray], fields: Sequence[str]) -> List[bytes]:
    """One JSON object per record of one channel, as the MCAP export writes
    it (the same field names and values), a few µs per message: a format
    string over the columns' tokens instead of a dict per message."""
    fmt = "{" + ",".join(f"{json.dumps(n)}:%s" for n in fields) + "}"
    cols = [_tokens(vals[n]) for n in fields]
    return [(fmt % row).encode() for row in zip(*cols)]


class LiveStream:
    """The Foxglove server over one daemon's ring."""

    def __init__(
        self,
        cfg: Config,
        host: str = "127.0.0.1",
        port: int = 8765,
        ring_name: Optional[str] = None,
        poll_s: float = 0.02,
        warn: Callable[[str], None] = lambda msg: None,
    ) -> None:
        fg = _sdk()
        self.cfg = cfg
        self.period = float(cfg.loop.period_s)
        self.ring_name = ring_name or dirs.ring_name(cfg)
        self.poll_s = poll_s
        self.warn = warn  # a refused ring, once per reason
        self.refused: Optional[str] = None
        self.ring: Optional[Ring] = None
        self._fd = -1  # the ring's segment, for client.ring_intact
        self.seen = 0
        self.lost = 0
        self.sent = 0  # records published
        self.t0_ns: Optional[int] = None
        self.ctx = fg.Context()
        try:
            self.server = fg.start_server(
                name="furuta-rt",
                host=host,
                port=port,
                capabilities=[],
                context=self.ctx,
                # 2 s of every channel per client; a client slower than that
                # loses its oldest messages (the SDK's choice), never the loop
                message_backlog_size=BACKLOG,
            )
        except RuntimeError as e:
            msg = str(e)
            hint = (
                f"port {port} on {host} is in use (another server?): give another with --port"
                if "in use" in msg
                else f"cannot listen on {host}:{port}"
            )
            raise FoxgloveError(f"{hint} ({msg})") from None
        vals = exports.mcap_values(records(1), self.period)  # the schemas' types
        self.channels: List[tuple] = []
        for topic, title, fields in exports.MCAP_GROUPS:
            schema = fg.Schema(
                name=title, encoding="jsonschema", data=exports.mcap_schema(title, fields, vals)
            )
            ch = fg.Channel(
                topic,
                schema=schema,
                message_encoding="json",
                context=self.ctx,
                metadata=exports.mcap_metadata(fields),
            )
            self.channels.append((ch, fields))
        self.events = fg.Channel(
            "/events",
            schema=fg.Schema(
                name="furuta_rt.Event", encoding="jsonschema", data=exports.EVENT_SCHEMA
            ),
            message_encoding="json",
            context=self.ctx,
        )

    @property
    def port(self) -> int:
        return int(self.server.port)

    def _open(self) -> bool:
        try:  # the ring's owner checked as `log dump --live` and the scope check it
            ring, fd = client.open_ring(self.cfg, self.ring_name)
        except client.NoDaemon:  # not there (yet): the daemon is not running
            return False
        except (client.ClientError, CoreError) as e:  # not the daemon's: never served
            if str(e) != self.refused:
                self.refused = str(e)
                self.warn(f"furuta-rt foxglove: {e}")
            return False
        self.refused = None
        self._drop()
        self.ring, self._fd = ring, fd
        self.seen = max(0, ring.write_count - 1)
        self.t0_ns = None
        return True

    def poll(self) -> int:
        """Publish what the ring holds since the last poll; the records sent."""
        if self.ring is None and not self._open():
            return 0
        assert self.ring is not None
        if not client.ring_intact(self._fd, self.ring):  # truncated: SIGBUS if read
            self.warn(f"furuta-rt foxglove: the log ring {self.ring_name} was truncated; not read")
            self._drop()
            return 0
        recs, self.seen, lost = self.ring.peek_since(self.seen)
        self.lost += lost
        if not len(recs):
            return 0
        self.publish(recs)
        return len(recs)

    def publish(self, recs: np.ndarray) -> None:
        period_ns = int(round(self.period * 1e9))
        ticks = recs["tick"].astype(np.int64)
        if self.t0_ns is None:
            self.t0_ns = time.time_ns() - int(ticks[0]) * period_ns
        times = self.t0_ns + ticks * period_ns  # int64 ns (a float loses ~256 ns here)
        live = [(ch, f) for ch, f in self.channels if ch.has_sinks()]
        if live:
            vals = exports.mcap_values(recs, self.period)
            tl = times.tolist()
            for ch, fields in live:
                for msg, t in zip(encode_rows(vals, fields), tl):
                    ch.log(msg, log_time=t)
        if self.events.has_sinks():
            for const, name in FLAG_EVENTS:
                for j in np.nonzero(recs["flags"] & getattr(lib, const))[0].tolist():
                    t_ns = int(times[j])
                    ev: Dict[str, Any] = {
                        "event": name,
                        "wall_time": _dt.datetime.fromtimestamp(
                            t_ns / 1e9, _dt.timezone.utc
                        ).isoformat(),
                        "tick": int(recs["tick"][j]),
                    }
                    if name == "trip":
                        ev["cause"] = trip_name(int(recs["trip_cause"][j]))
                    self.events.log(ev, log_time=t_ns)
        self.sent += len(recs)

    def serve(self, stop: Callable[[], bool] = lambda: False) -> None:
        """Poll until ``stop()``; a daemon that went away is waited for (its
        next ring is opened when it comes back)."""
        idle_since = time.monotonic()
        while not stop():
            time.sleep(self.poll_s)
            if self.poll():
                idle_since = time.monotonic()
            elif self.ring is not None and time.monotonic() - idle_since > 2.0:
                # nothing for 2 s: the daemon stopped or restarted (a new ring)
                idle_since = time.monotonic()
                self._drop()

    def _drop(self) -> None:
        self.ring = None
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def close(self) -> None:
        self._drop()
        self.server.stop()
