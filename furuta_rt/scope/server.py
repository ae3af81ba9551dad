"""The scope's web server (aiohttp): the page, its static files, one websocket.

Read-only by construction:

* the records come from the daemon's log ring, opened as an *observer*
  (``Ring.open(name, consumer=False)``: the segment is mapped PROT_READ and
  the read counter is never touched, so the drain and the RT thread see no
  difference; records the ring overwrites before the scope reads them are
  lost to the scope only, and counted);
* the only control-socket request is ``status``, once a second, from a
  worker thread with a 1 s timeout (the supervisor answers it as it answers
  ``furuta-rt status``);
* the HTTP side has GET routes only, and what a browser sends on the
  websocket is read and ignored.

Frames are built at a fixed display rate (``rate_hz``, 30 by default) and
put into a bounded queue per browser; a browser that does not keep up loses
frames (counted, and shown on its page), never the server's time.
"""

from __future__ import annotations

import asyncio
import collections
import json
import os
import time
from pathlib import Path
from typing import Any, Callable, Deque, Dict, List, Optional, Set

from aiohttp import WSMsgType, web
from aiohttp.web_runner import GracefulExit

from furuta_rt.config.types import Config
from furuta_rt.core import Ring, records
from furuta_rt.runtime import client, dirs
from furuta_rt.scope import guard
from furuta_rt.scope.frames import SIGNALS, FrameBuilder

STATIC = Path(__file__).resolve().parent / "static"
#: frames a browser may have waiting before new ones are dropped for it
CLIENT_QUEUE = 16
#: frames kept for a page that connects (about 20 s at 30 Hz)
HISTORY = 600


def audience(bind: str) -> str:
    """Who can open the page, for the startup line."""
    if bind in ("127.0.0.1", "localhost", "::1") or bind.startswith("127."):
        return "loopback only: users and programs on this machine"
    if bind in ("0.0.0.0", "::", ""):
        return "ALL network interfaces: anyone who can reach this machine on this port"
    return f"anyone who can reach {bind} on this port"


class Client:
    def __init__(self, ws: web.WebSocketResponse) -> None:
        self.ws = ws
        self.queue: asyncio.Queue[str] = asyncio.Queue(CLIENT_QUEUE)
        self.dropped = 0


class Source:
    """The daemon's ring, observed; re-opened when the daemon restarts."""

    def __init__(self, cfg: Config, ring_name: Optional[str] = None) -> None:
        self.name = ring_name or dirs.ring_name(cfg)
        self.cfg = cfg
        self.ring: Optional[Ring] = None
        self._fd = -1  # the segment's descriptor: its size is checked before each read
        self.seen = 0
        self.idle_since = time.monotonic()
        self._next_open = 0.0
        self.error = "not opened yet"

    def read(self) -> tuple:
        """(records, lost) observed since the last call; empty while no
        daemon runs."""

        now = time.monotonic()
        if self.ring is None or now - self.idle_since > 1.0:
            if now >= self._next_open:
                self._next_open = now + 1.0
                self._reopen()
            if self.ring is None:
                return records(0), 0
        if not guard.intact(self._fd, self.ring):  # truncated under the mapping: SIGBUS if read
            self._drop(f"the log ring {self.name} was truncated; not read")
            return records(0), 0
        recs, seen, lost = self.ring.peek_since(self.seen)
        if seen < self.seen:  # a new segment under the same name
            self.seen = 0
            return records(0), 0
        self.seen = seen
        if len(recs):
            self.idle_since = now
        return recs, lost

    def _drop(self, why: str) -> None:
        self.ring = None
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        self.error = why

    def _reopen(self) -> None:
        try:
            ring, fd = guard.open_ring(self.name, self.cfg)
        except Exception as e:  # not there (yet), unreadable, not the daemon's, not a ring
            self._drop(str(e))
            return
        self.error = ""
        if self.ring is not None and ring.write_count == self.ring.write_count:
            os.close(fd)
            return  # the same (stalled or stopped) segment
        self._drop("")
        self.ring, self._fd = ring, fd
        # start at the newest records: what came before is the log's business
        self.seen = max(0, ring.write_count - 1)
        self.idle_since = time.monotonic()


class Scope:
    def __init__(
        self,
        cfg: Config,
        rate_hz: float = 30.0,
        window_s: float = 10.0,
        status: Optional[Callable[[], Dict[str, Any]]] = None,
        bind: str = "127.0.0.1",
    ) -> None:
        self.cfg = cfg
        self.rate_hz = rate_hz
        self.window_s = window_s
        self.bind = bind
        self.port = 0  #: the port served (set once bound): the WebSocket's Host must name it
        self.source = Source(cfg)
        self.frames = FrameBuilder(cfg.loop.period_s)
        self.history: Deque[str] = collections.deque(maxlen=HISTORY)
        self.clients: Set[Client] = set()
        self.status: Dict[str, Any] = {"state": "no daemon"}
        self._status_fn = status or self._socket_status
        self._tasks: List[asyncio.Task[Any]] = []

    # ---- what the page gets ----------------------------------------------------------

    def meta(self) -> Dict[str, Any]:
        s = self.cfg.safety
        return {
            "type": "meta",
            "controller": self.cfg.controller.kind,
            "period_s": self.cfg.loop.period_s,
            "rate_hz": self.rate_hz,
            "window_s": self.window_s,
            "tau_max_nm": s.tau_max_nm,
            "q2_limit_rad": s.q2_limit_rad,
            "q1_limit_rad": s.q1_limit_rad,
            "signals": [{"key": k, "label": lab, "unit": u} for k, lab, u in SIGNALS],
            "audience": audience(self.bind),
            "read_only": True,
        }

    def _socket_status(self) -> Dict[str, Any]:

        return client.request(self.cfg, "status", timeout_s=1.0)["status"]

    async def _poll_status(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            try:
                st = await loop.run_in_executor(None, self._status_fn)
                self.status = {
                    k: st.get(k)
                    for k in (
                        "state",
                        "loop_state",
                        "trip_cause",
                        "ticks",
                        "overruns",
                        "ring_drops",
                        "wake_latency_us_max",
                        "log",
                        "timing",
                    )
                }
            except Exception as e:  # no daemon: the page says so
                self.status = {"state": "no daemon", "error": str(e)[:200]}
            await asyncio.sleep(1.0)

    async def _produce(self) -> None:
        period = 1.0 / self.rate_hz
        nxt = time.monotonic()
        last_sent = 0.0
        while True:
            nxt += period
            recs, lost = self.source.read()
            fr = self.frames.frame(recs, lost)
            now = time.monotonic()
            if fr is not None:
                fr["daemon"] = self.status
                self.publish(json.dumps(fr, allow_nan=False))
                last_sent = now
            elif now - last_sent > 1.0:  # no records: say why, once a second (not kept)
                last_sent = now
                self.publish(
                    json.dumps(
                        {
                            "type": "idle",
                            "daemon": self.status,
                            "ring": self.source.name,
                            "ring_error": self.source.error,
                        }
                    ),
                    keep=False,
                )
            delay = nxt - time.monotonic()
            if delay < -1.0:  # far behind (suspended): do not catch up in a burst
                nxt = time.monotonic()
            await asyncio.sleep(max(0.0, delay))

    def publish(self, msg: str, keep: bool = True) -> None:
        if keep:
            self.history.append(msg)
        for c in list(self.clients):
            try:
                c.queue.put_nowait(msg)
            except asyncio.QueueFull:
                c.dropped += 1  # this browser is slow: it loses the frame

    # ---- HTTP --------------------------------------------------------------------------

    async def index(self, request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def no_icon(self, request: web.Request) -> web.StreamResponse:
        return web.Response(status=204)

    async def websocket(self, request: web.Request) -> web.StreamResponse:
        host, origin = request.headers.get("Host"), request.headers.get("Origin")
        port = self.port or (request.url.port or 80)
        if not guard.host_ok(host, self.bind, port) or not guard.origin_ok(origin, host):
            return web.Response(
                status=403,
                text=f"refused: Host {host!r}, Origin {origin!r} are not this scope's "
                f"({self.bind}:{port}); open the page at the address the scope printed\n",
            )
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=4096)
        await ws.prepare(request)
        c = Client(ws)
        # what came before it connected (taken as it joins: no frame missed or repeated)
        past = list(self.history)
        self.clients.add(c)
        await ws.send_str(json.dumps(self.meta()))
        await ws.send_str('{"type": "history", "frames": [' + ",".join(past) + "]}")
        sender = asyncio.ensure_future(self._send(c))
        try:  # (the queue holds what was published while the history went out)
            async for msg in ws:  # read-only: whatever a page sends is ignored
                if msg.type in (WSMsgType.ERROR, WSMsgType.CLOSE):
                    break
        finally:
            self.clients.discard(c)
            sender.cancel()
        return ws

    async def _send(self, c: Client) -> None:
        sent_dropped = 0
        try:
            while not c.ws.closed:
                msg = await c.queue.get()
                if c.dropped != sent_dropped:  # tell the page what it lost
                    sent_dropped = c.dropped
                    await c.ws.send_str(json.dumps({"type": "dropped", "dropped": c.dropped}))
                await c.ws.send_str(msg)
        except (ConnectionError, RuntimeError, asyncio.CancelledError):
            pass

    def app(self) -> web.Application:
        app = web.Application()
        app.router.add_get("/", self.index)
        app.router.add_get("/ws", self.websocket)
        app.router.add_get("/favicon.ico", self.no_icon)
        app.router.add_static("/static/", STATIC, show_index=False)
        app.on_startup.append(self._start)
        app.on_cleanup.append(self._stop)
        return app

    async def _start(self, app: web.Application) -> None:
        self._tasks = [
            asyncio.ensure_future(self._produce()),
            asyncio.ensure_future(self._poll_status()),
        ]

    async def _stop(self, app: web.Application) -> None:
        for t in self._tasks:
            t.cancel()
        for c in list(self.clients):
            await c.ws.close()


def serve(
    cfg: Config, port: int, bind: str, rate_hz: float, window_s: float, say: Callable[[str], None]
) -> None:
    """Run the scope until interrupted; prints the URL and who can see it."""
    scope = Scope(cfg, rate_hz=rate_hz, window_s=window_s, bind=bind)

    async def main() -> None:
        runner = web.AppRunner(scope.app(), handle_signals=True)
        await runner.setup()
        site = web.TCPSite(runner, bind, port)
        await site.start()
        addrs = runner.addresses
        real_port = addrs[0][1] if addrs else port
        scope.port = real_port
        host = f"[{bind}]" if ":" in bind else bind
        say(
            f"furuta-rt scope: http://{host}:{real_port}/  ({audience(bind)}; read-only: it "
            f"cannot arm, disarm or set; {rate_hz:g} Hz, ring {scope.source.name})"
        )
        try:
            while True:
                await asyncio.sleep(3600)
        finally:
            await runner.cleanup()

    # SIGTERM and SIGINT end the scope normally: exit 0 once the pages are
    # closed (aiohttp turns both into GracefulExit, a SystemExit of code 1)
    try:
        asyncio.run(main())
    except (KeyboardInterrupt, GracefulExit):
        pass
