"""The scope shows the loop's timing live (issue 26, item 2): the daemon's
status carries the histograms of its C statistics, the scope forwards them
in every frame, and the page draws them in a small panel."""

from __future__ import annotations

import asyncio
import json
import os
import time
from pathlib import Path

import pytest
from conftest import ROOT
from scopehelp import Daemon, start_scope, write_cfg
from test_scope_browser import CHROMIUM, FLAGS, _browser_or_skip, _wait


async def _frames(url: str, n: int):
    import aiohttp

    out = []
    async with aiohttp.ClientSession() as s:
        async with s.ws_connect(url.replace("http://", "ws://") + "/ws") as ws:
            end = time.monotonic() + 20
            while len(out) < n and time.monotonic() < end:
                msg = await asyncio.wait_for(ws.receive(), 5)
                m = json.loads(msg.data)
                if m.get("type") == "frame" and (m.get("daemon") or {}).get("timing"):
                    out.append(m)
    return out


@pytest.mark.rt
def test_the_daemon_status_and_the_scope_frames_carry_the_histograms(tmp_path):
    pytest.importorskip("aiohttp")
    d = Daemon(write_cfg(tmp_path), tmp_path)
    scope = None
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        st = d.status()
        t = st["timing"]
        assert set(t) == {"wake_latency_us", "compute_us"}  # sim: no timed I/O
        h = t["wake_latency_us"]
        assert 0 < sum(h["counts"]) <= d.status()["ticks"]
        assert len(h["edges"]) == len(h["counts"]) + 1 and h["p50"] <= h["p99"] <= h["max"]
        scope, url, _ = start_scope(d.cfg)
        frames = asyncio.run(_frames(url, 3))
        assert frames, "no frame with the daemon's timing"
        ft = frames[-1]["daemon"]["timing"]
        assert sum(ft["compute_us"]["counts"]) >= sum(t["compute_us"]["counts"])  # it grows
        if CHROMIUM:
            sync_playwright = _browser_or_skip()
            with sync_playwright() as p:
                b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
                page = b.new_page()
                errors: list = []
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.goto(url)
                _wait(page, "window.scopeState.timingDrawn > 1", 20, "no timing panel drawn")
                text = page.text_content("#timingtext")
                assert "wake latency p99" in text and "compute p99" in text, text
                art = Path(os.environ.get("FURUTA_ARTIFACTS", ROOT / "artifacts"))
                art.mkdir(parents=True, exist_ok=True)
                page.locator("#timingpanel").screenshot(path=str(art / "scope-timing.png"))
                b.close()
            assert not errors, errors
    finally:
        if scope is not None:
            scope.terminate()
            scope.wait(10)
        assert d.stop() == 0
