"""The live scope in a real browser: a daemon on the simulated rig, the scope
beside it, the page in headless Chromium (Debian's, driven by Playwright;
no browser is downloaded).  The page must advance, draw what the run log
holds, and stay live over a trip and a re-arm.  A screenshot is saved in
artifacts/ (FURUTA_ARTIFACTS overrides)."""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from scopehelp import Daemon, latest_log, start_scope, write_cfg

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _browser_or_skip():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if os.environ.get("CI"):
            raise
        pytest.skip("playwright is not installed (the test extra has it)")
    if not CHROMIUM:
        if os.environ.get("CI"):
            pytest.fail("chromium is missing: .ci/run installs Debian's chromium")
        pytest.skip("no system chromium (apt-get install chromium)")
    return sync_playwright


def _wait(page, expr: str, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = page.evaluate(expr)
        if v:
            return v
        time.sleep(0.1)
    seen = page.evaluate(
        "JSON.stringify({f: window.scopeState.frames, s: window.scopeState.shownState})"
    )
    raise AssertionError(f"{what}: {seen}")


DRAWN = """() => {
  const out = {ticks: window.scopeState.drawnTicks, dropped: window.scopeState.dropped};
  for (const id of ["q1", "tau"]) {
    const u = window.scopeState.plots[id];
    out[id] = {x: u.data[0], cols: u._spec.columns, data: u.data.slice(1)};
  }
  return out;
}"""


def test_scope_page_follows_the_run_over_a_trip_and_a_rearm(tmp_path):
    sync_playwright = _browser_or_skip()
    cfg_path = write_cfg(tmp_path)
    d = Daemon(cfg_path, tmp_path)
    scope = None
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        scope, url, line = start_scope(d.cfg)
        assert "127.0.0.1" in url and "loopback" in line and "read-only" in line
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 960})
            errors: list = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url)
            _wait(page, "window.scopeState.frames > 20", 20, "the plot does not advance")
            t0 = page.evaluate("window.scopeState.lastTick")
            time.sleep(0.5)
            assert page.evaluate("window.scopeState.lastTick") > t0 + 200  # ticks since
            _wait(page, "window.scopeState.shownState === 'ENGAGED'", 10, "not ENGAGED")
            # the torque axis is scaled to the data, not to ±tau_max (10 N·m here)
            time.sleep(0.5)
            tau_scale = page.evaluate(
                "(() => { const u = window.scopeState.plots.tau; const d = u.data;"
                " let m = 0; for (let i = 1; i < d.length; i++) for (const v of d[i])"
                " if (v != null) m = Math.max(m, Math.abs(v));"
                " return [u.scales.y.min, u.scales.y.max, m, u.series.length]; })()"
            )
            assert tau_scale[2] < 5 and max(abs(tau_scale[0]), abs(tau_scale[1])) < 8, tau_scale
            assert tau_scale[3] == 4  # x, and tau's last, min and max: no ±tau_max lines
            assert "limit ±10 N·m" in page.text_content("#plot-tau")
            # the header's loop t is the plots' x axis (t since engagement beside it)
            # both are set by one render: read them in one evaluate, no timing involved
            shown, drawn_x = page.evaluate(
                "[document.getElementById('t_run').textContent,"
                " window.scopeState.plots.q1.data[0].at(-1)]"
            )
            assert abs(float(shown) - drawn_x) < 1e-3, (shown, drawn_x)
            # a trip: the page shows it and keeps going
            d.cli("sim", "push", "--tau-pend", "0.6", "--seconds", "0.5")
            d.wait_state("TRIPPED", timeout=10)
            _wait(page, "window.scopeState.shownState === 'TRIPPED'", 10, "no TRIPPED shown")
            assert page.text_content("#trip") == "q2_limit"
            f_trip = page.evaluate("window.scopeState.frames")
            # re-arm: live again
            d.cli("sim", "place", "0", "0", "0", "0")
            time.sleep(0.3)
            d.cli("arm")
            d.wait_state("ENGAGED")
            _wait(page, "window.scopeState.shownState === 'ENGAGED'", 10, "not ENGAGED again")
            time.sleep(1.5)
            assert page.evaluate("window.scopeState.frames") > f_trip + 20
            assert page.text_content("#trip") == "none"
            drawn = page.evaluate(DRAWN)
            art = Path(os.environ.get("FURUTA_ARTIFACTS", ROOT / "artifacts"))
            art.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(art / "scope-browser.png"), full_page=True)
            browser.close()
        assert not errors, errors
    finally:
        if scope is not None:
            scope.terminate()
            scope.wait(10)
        assert d.stop() == 0
    run = latest_log()
    by_tick = {int(t): i for i, t in enumerate(run.records["tick"])}
    period = run.header["config"]["loop"]["period_s"]
    first_of = dict(zip(drawn["ticks"]["last"], drawn["ticks"]["first"]))  # frame: last -> first
    for plot, sig, field in (("q1", "q1", "q1_m"), ("tau", "tau", "tau")):
        x = np.array(drawn[plot]["x"], dtype=float)
        cols = drawn[plot]["cols"]
        last = np.array(drawn[plot]["data"][cols.index([sig, 0])], dtype=float)
        lo = np.array(drawn[plot]["data"][cols.index([sig, 1])], dtype=float)
        hi = np.array(drawn[plot]["data"][cols.index([sig, 2])], dtype=float)
        ticks = np.rint(x / period).astype(int)
        assert len(ticks) > 100 and (np.diff(ticks) > 0).all()  # seconds at 30 Hz, in order
        vals = run.records[field]
        for k, tick in enumerate(ticks):
            i = by_tick[int(tick)]
            assert abs(vals[i] - last[k]) <= 1e-9 * max(1.0, abs(vals[i])), (plot, tick)
            # min and max over the frame's own ticks, spikes included
            seg = vals[by_tick[first_of[int(tick)]] : i + 1]
            assert abs(seg.min() - lo[k]) <= 1e-9 and abs(seg.max() - hi[k]) <= 1e-9, (plot, tick)


def test_scope_is_read_only_and_loopback_by_default(tmp_path):
    pytest.importorskip("aiohttp")
    cfg_path = write_cfg(tmp_path)
    scope, url, line = start_scope(str(cfg_path))  # no daemon: the page says so
    try:
        assert url.startswith("http://127.0.0.1:") and "loopback only" in line
        page = urllib.request.urlopen(url + "/").read().decode()
        assert "scope.js" in page and "uPlot" in page
        for method in ("POST", "PUT", "DELETE"):
            req = urllib.request.Request(url + "/", method=method, data=b"{}")
            with pytest.raises(urllib.error.HTTPError) as e:
                urllib.request.urlopen(req)
            assert e.value.code == 405
        lic = urllib.request.urlopen(url + "/static/uPlot.LICENSE").read().decode()
        assert "MIT" in lic
    finally:
        scope.terminate()
        scope.wait(10)


def test_a_slow_page_loses_frames_and_never_holds_up_the_others():
    pytest.importorskip("aiohttp")
    from furuta_rt import config
    from furuta_rt.scope import server

    async def main():
        sc = server.Scope(config.defaults(), status=lambda: {})

        class FakeWS:
            closed = False

        slow, fast = server.Client(FakeWS()), server.Client(FakeWS())
        sc.clients = {slow, fast}
        for i in range(server.CLIENT_QUEUE * 3):
            t0 = time.perf_counter()
            sc.publish(json.dumps({"type": "frame", "seq": i}))
            assert time.perf_counter() - t0 < 0.05  # never waits on a page
            while not fast.queue.empty():  # the fast page reads everything
                fast.queue.get_nowait()
        return slow.dropped, fast.dropped, slow.queue.qsize()

    dropped, fast_dropped, waiting = asyncio.run(main())
    assert dropped == 2 * server.CLIENT_QUEUE and fast_dropped == 0
    assert waiting == server.CLIENT_QUEUE  # bounded


def test_without_a_daemon_the_page_says_so(tmp_path):
    sync_playwright = _browser_or_skip()
    scope, url, _ = start_scope(str(write_cfg(tmp_path)))
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
            page = browser.new_page()
            page.goto(url)
            _wait(page, "window.scopeState.shownState === 'no daemon'", 10, "no idle state")
            assert "no records from the loop" in page.text_content("#conn")
            assert page.evaluate("window.scopeState.frames") == 0
            browser.close()
    finally:
        scope.terminate()
        scope.wait(10)


def test_the_scope_observes_the_ring_without_consuming_it():
    """The drain (the ring's consumer) gets every record while the scope reads
    the same ring: the observer never moves the read counter."""
    from furuta_rt import config
    from furuta_rt.core import Ring, records
    from furuta_rt.scope import frames, server

    name = f"/furuta-rt-scopetest-{os.getpid()}"
    ring = Ring.create(1024, name)
    try:
        cfg = config.defaults()
        src = server.Source(cfg, ring_name=name)
        build = frames.FrameBuilder(1e-3)
        src.read()  # opens it
        seen = []
        for k in range(5):
            r = records(30)
            r["tick"] = np.arange(30) + 30 * k
            r["tau"] = np.sin(r["tick"])
            for one in r:
                assert ring.push(one)
            recs, lost = src.read()
            fr = build.frame(recs, lost)
            seen.append(fr)
            assert ring.read_count == 0  # nothing consumed by the scope
        got = ring.drain()
        assert len(got) == 150 and ring.read_count == 150
        last = seen[-1]
        assert last["tick0"] == 120 and last["tick"] == 149
        assert last["tau"][1] == pytest.approx(np.sin(np.arange(120, 150)).min())
        assert last["tau"][2] == pytest.approx(np.sin(np.arange(120, 150)).max())
    finally:
        ring.unlink()
