#!/usr/bin/env python3
"""What the live Foxglove stream costs the real-time loop: the loop's wake-up
latency with and without `furuta-rt foxglove` (and a client subscribed to
every channel) beside a real-time run, alternately, in the same run on the
same machine, with cyclictest beside them when it is installed.

Each round runs, one after the other:

1. ``furuta-rt run`` of the fast tau_fl experiment for ``--seconds``
   (SCHED_FIFO, sim backend, Python drain), nothing else;
2. the same with ``furuta-rt foxglove`` observing its ring and a WebSocket
   client (the `websockets` package, Foxglove's protocol) subscribed to
   /arm, /pendulum, /torque, /loop and /events: 4000 JSON messages a second;
3. cyclictest (``apt-get install rt-tests``) for the same time.

It prints the wake-up latency percentiles of each (the loop's, from the run
summary), the loop's ring drops (the RT side: must be 0), what the server
missed in the ring (overwritten before it read them: must be 0) and what
the client received.

    .venv/bin/python tools/bench_foxglove.py --seconds 60 --rounds 2

Target (issue 26): with the stream, p99 within 10 % of the run without it,
and no ring record dropped.  On a shared VM the p99 swings between runs by
more than that with nothing changed: compare the rounds, and cyclictest's.
Needs root or LimitRTPRIO/CAP_SYS_NICE for SCHED_FIFO.
"""

from __future__ import annotations

import argparse
import json
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_alongside import bench_env, median_lines, ratio_line, rounds  # noqa: E402
from bench_rt import QS  # noqa: E402
from bench_scope import run_cmd  # noqa: E402

TOPICS = ["/arm", "/pendulum", "/torque", "/loop", "/events"]


class FoxClient:
    """A Foxglove WebSocket client subscribed to every channel, in a thread."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.messages = 0
        self.error: Optional[str] = None
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        from websockets.sync.client import connect

        try:
            with connect(
                f"ws://127.0.0.1:{self.port}",
                subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],  # type: ignore[list-item]
            ) as ws:
                subscribed = False
                while not self._stop.is_set():
                    try:
                        msg = ws.recv(timeout=0.5)
                    except TimeoutError:
                        continue
                    if isinstance(msg, str):
                        j = json.loads(msg)
                        if j.get("op") == "advertise" and not subscribed:
                            subs = [
                                {"id": i + 1, "channelId": c["id"]}
                                for i, c in enumerate(j["channels"])
                                if c["topic"] in TOPICS
                            ]
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                            subscribed = True
                    elif msg[0] == 1:
                        struct.unpack_from("<IQ", msg, 1)
                        self.messages += 1
        except Exception as e:  # reported, the benchmark goes on
            self.error = f"{type(e).__name__}: {e}"

    def stop(self) -> None:
        self._stop.set()
        self._t.join(15)


def one_run(
    cfg: Path, seconds: float, priority: int, stream: bool, env: Dict[str, str]
) -> Dict[str, Any]:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "summary.json"
        fx = cl = None
        if stream:
            fx = subprocess.Popen(
                [sys.executable, "-m", "furuta_rt", "foxglove", "--config", str(cfg),
                 "--port", "0"],
                cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
            )  # fmt: skip
            assert fx.stdout is not None
            line = fx.stdout.readline()
            port = int(line.split("ws://", 1)[1].split()[0].rsplit(":", 1)[1])
            cl = FoxClient(port)
            time.sleep(2.0)  # connected and subscribed before the run starts
        try:
            subprocess.run(
                run_cmd(cfg, seconds, priority, out),
                cwd=ROOT,
                env=env,
                check=True,
                stdout=subprocess.DEVNULL,
                timeout=seconds + 120,
            )
        finally:
            tail = ""
            if cl is not None:
                cl.stop()
            if fx is not None:
                fx.terminate()
                tail = fx.communicate(timeout=10)[0]
        s = json.loads(out.read_text())
    lp = s["loop"]
    lat = lp["wake_latency_us"]
    res: Dict[str, Any] = {
        "lat": {"p50": lat["p50"], "p99": lat["p99"], "p99.9": lat["p999"], "max": lat["max"]},
        "drops": lp["ring_drops"],
        "overruns": lp["overruns"],
        "ticks": lp["ticks"],
    }
    if cl is not None:
        # "... N records published, M overwritten before they could be read"
        words = tail.replace(",", "").split()
        pub = int(words[words.index("records") - 1]) if "records" in words else -1
        lost = int(words[words.index("overwritten") - 1]) if "overwritten" in words else -1
        res["stream"] = {"published": pub, "lost": lost, "received": cl.messages,
                         "error": cl.error}  # fmt: skip
    return res


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="length of each run, s")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "paper" / "fl-fast.yaml")
    a = ap.parse_args(argv)
    env = bench_env("bench-foxglove-")
    rows = rounds(
        a.rounds,
        a.seconds,
        a.priority,
        lambda stream: one_run(a.config, a.seconds, a.priority, stream, env),
        "the Foxglove stream",
    )
    print()
    print(f"wake-up latency, us (SCHED_FIFO prio {a.priority}, 1 ms, {a.seconds:g} s per run)")
    print(f"{'round':>5} {'':18} " + " ".join(f"{k:>8}" for k in QS) + f" {'drops':>6}")
    for i, r in enumerate(rows):
        for name, key in (("furuta-rt alone", "without"), ("with foxglove", "with"),
                          ("cyclictest", "cyclictest")):  # fmt: skip
            if key not in r:
                continue
            x = r[key]
            print(
                f"{i + 1 if key == 'without' else '':>5} {name:18} "
                + " ".join(f"{x['lat'][k]:8.1f}" for k in QS)
                + (f" {x['drops']:6d}" if "drops" in x else "")
            )
        print(ratio_line(r))
        st = r["with"]["stream"]
        print(
            f"{'':>5} stream: {st['published']} records published, {st['lost']} missed in the "
            f"ring, {st['received']} messages received"
            + (f", client error: {st['error']}" if st["error"] else "")
        )
    lines = median_lines(rows, "the stream", 1)
    print(lines[0])
    print(
        lines[1]
        + "; records the stream missed: "
        + ", ".join(str(r["with"]["stream"]["lost"]) for r in rows)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
