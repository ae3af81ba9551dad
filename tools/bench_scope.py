#!/usr/bin/env python3
"""What the live scope costs the real-time loop: the loop's wake-up latency
with and without `furuta-rt scope` (and a page open on it) beside a
real-time run, alternately, in the same run on the same machine, with
cyclictest beside them when it is installed.

Each round runs, one after the other:

1. ``furuta-rt run`` of the fast tau_fl experiment for ``--seconds``
   (SCHED_FIFO, sim backend, Python drain), nothing else;
2. the same with ``furuta-rt scope`` observing its ring and a viewer on the
   page: headless Chromium (Debian's, through Playwright) rendering the
   plots, or with ``--viewer ws`` a bare websocket client;
3. cyclictest (``apt-get install rt-tests``) for the same time, one thread
   at the same priority and interval.

It prints the wake-up latency percentiles of each (whole microseconds, as
cyclictest reports them), the ring drops of the loop (the RT side: must be
0) and what the scope itself lost or dropped (its side: allowed).

    .venv/bin/python tools/bench_scope.py --seconds 60 --rounds 2

Target (issue 15): with the scope, p99 within 10 % of the run without it,
and zero ring drops.  On a shared VM the p99 swings between runs by more
than that with nothing changed: compare the rounds, and cyclictest's.
Needs root or LimitRTPRIO/CAP_SYS_NICE for SCHED_FIFO.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_alongside import bench_env, median_lines, ratio_line, rounds  # noqa: E402
from bench_rt import QS  # noqa: E402

FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def run_cmd(cfg: Path, seconds: float, priority: int, out: Path) -> List[str]:
    sets = [
        f"experiment.duration_s={seconds}",
        f"experiment.window_s=[0, {seconds}]",
        f"loop.priority={priority}",
        "loop.require_realtime=true",
        "loop.ring_capacity=16384",
        # a VM stall must not end the run early (the timing is what is measured)
        "safety.max_consecutive_overruns=0",
        "safety.jump_limit_rad=0",
        "safety.dq1_limit_rad_s=0",
        "safety.dq2_limit_rad_s=0",
        "safety.heartbeat_timeout_s=2.0",
    ]
    cmd = [
        sys.executable,
        "-m",
        "furuta_rt",
        "run",
        "--config",
        str(cfg),
        "--quiet",
        "--summary-json",
        str(out),
    ]
    for s in sets:
        cmd += ["--set", s]
    return cmd


class Viewer:
    """A page on the scope for the whole run: Chromium, or a websocket client."""

    def __init__(self, url: str, kind: str) -> None:
        self.url, self.kind = url, kind
        self.frames = 0
        self.last: Dict[str, Any] = {}
        self.error: Optional[str] = None
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        try:
            self._browser() if self.kind == "browser" else self._ws()
        except Exception as e:  # reported, the benchmark goes on
            self.error = f"{type(e).__name__}: {e}"

    def _browser(self) -> None:
        from playwright.sync_api import sync_playwright

        exe = shutil.which("chromium") or shutil.which("chromium-browser")
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=exe, headless=True, args=FLAGS)
            page = b.new_page(viewport={"width": 1280, "height": 960})
            page.goto(self.url)
            while not self._stop.wait(1.0):
                st = page.evaluate(
                    "({f: window.scopeState.frames, d: window.scopeState.dropped,"
                    " l: window.scopeState.last ? window.scopeState.last.lost : 0})"
                )
                self.frames, self.last = st["f"], {"dropped": st["d"], "lost": st["l"]}
            b.close()

    def _ws(self) -> None:
        import asyncio

        import aiohttp

        async def main() -> None:
            async with aiohttp.ClientSession() as s:
                async with s.ws_connect(self.url.replace("http://", "ws://") + "ws") as ws:
                    while not self._stop.is_set():
                        try:
                            msg = await asyncio.wait_for(ws.receive(), 1.0)
                        except asyncio.TimeoutError:
                            continue
                        if msg.type != aiohttp.WSMsgType.TEXT:
                            break
                        m = json.loads(msg.data)
                        if m.get("type") == "frame":
                            self.frames += 1
                            self.last["lost"] = m["lost"]
                        elif m.get("type") == "dropped":
                            self.last["dropped"] = m["dropped"]

        asyncio.run(main())

    def stop(self) -> None:
        self._stop.set()
        self._t.join(15)


def one_run(
    cfg: Path, seconds: float, priority: int, scope: bool, viewer: str, env: Dict[str, str]
) -> Dict[str, Any]:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "summary.json"
        sc = v = None
        if scope:
            sc = subprocess.Popen(
                [sys.executable, "-m", "furuta_rt", "scope", "--config", str(cfg), "--port", "0"],
                cwd=ROOT,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
            )
            assert sc.stdout is not None
            line = sc.stdout.readline()
            url = "http://" + line.split("http://", 1)[1].split()[0]
            v = Viewer(url, viewer)
            time.sleep(2.0)  # the page is up before the run starts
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
            if v is not None:
                v.stop()
            if sc is not None:
                sc.terminate()
                sc.wait(10)
        s = json.loads(out.read_text())
    lp = s["loop"]
    lat = lp["wake_latency_us"]
    res = {
        "lat": {"p50": lat["p50"], "p99": lat["p99"], "p99.9": lat["p999"], "max": lat["max"]},
        "drops": lp["ring_drops"],
        "overruns": lp["overruns"],
        "ticks": lp["ticks"],
        "policy": lp["policy"],
    }
    if v is not None:
        res["viewer"] = {"frames": v.frames, **v.last, "error": v.error}
    return res


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="length of each run, s")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--viewer", choices=["browser", "ws"], default="browser")
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "paper" / "fl-fast.yaml")
    a = ap.parse_args(argv)
    if a.viewer == "browser" and not (shutil.which("chromium") or shutil.which("chromium-browser")):
        print("no chromium: apt-get install chromium, or use --viewer ws", file=sys.stderr)
        return 2
    env = bench_env("bench-scope-")
    rows = rounds(
        a.rounds,
        a.seconds,
        a.priority,
        lambda scope: one_run(a.config, a.seconds, a.priority, scope, a.viewer, env),
        f"the scope and a {a.viewer} viewer",
    )
    print()
    print(f"wake-up latency, us (SCHED_FIFO prio {a.priority}, 1 ms, {a.seconds:g} s per run)")
    print(
        f"{'round':>5} {'':18} " + " ".join(f"{k:>8}" for k in QS) + f" {'drops':>6}"
        f" {'overruns':>9}"
    )
    for i, r in enumerate(rows):
        for name, key in (
            ("furuta-rt alone", "without"),
            ("with scope", "with"),
            ("cyclictest", "cyclictest"),
        ):
            if key not in r:
                continue
            x = r[key]
            extra = f" {x['drops']:6d} {x['overruns']:9d}" if "drops" in x else ""
            print(
                f"{i + 1 if key == 'without' else '':>5} {name:18} "
                + " ".join(f"{np.floor(x['lat'][k]):8.0f}" for k in QS)
                + extra
            )
        print(ratio_line(r))
        vw = r["with"].get("viewer", {})
        print(
            f"{'':>5} viewer: {vw.get('frames', 0)} frames shown, scope lost "
            f"{vw.get('lost', 0)} records, dropped {vw.get('dropped', 0)} frames for the page"
            + (f", error: {vw['error']}" if vw.get("error") else "")
        )
    for line in median_lines(rows, "the scope", 0):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
