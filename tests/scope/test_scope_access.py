"""Who the scope trusts (issue 21, items 3 and 5): a ring of another user
is not shown, a ring truncated under the scope is dropped without SIGBUS,
and the WebSocket refuses a foreign Origin or Host (403)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import ROOT

from furuta_rt import config
from furuta_rt.core import Ring, records
from furuta_rt.runtime import client
from furuta_rt.scope import guard, server


def _ring_with_fake_torque(name: str) -> Ring:
    ring = Ring.create(1024, name)
    r = records(10)
    r["tick"] = np.arange(10)
    r["tau"] = 99.0
    for one in r:
        assert ring.push(one)
    return ring


@pytest.mark.root
def test_a_ring_of_another_user_is_refused(tmp_path):
    """The issue's reproduction: another user creates the ring's name while
    no daemon runs and feeds it tau = 99 N·m records."""
    if os.geteuid() != 0:
        pytest.skip("needs root to give a segment to another user")
    cfg = config.defaults()
    name = f"/furuta-rt-scopeowner-{os.getpid()}"
    ring = _ring_with_fake_torque(name)
    try:
        os.chown(f"/dev/shm{name}", 65534, 65534)  # nobody's segment now
        src = server.Source(cfg, ring_name=name)
        recs, _ = src.read()
        assert len(recs) == 0 and src.ring is None
        assert "uid 65534" in src.error and "not to the daemon's user" in src.error
        os.chown(f"/dev/shm{name}", 0, 0)
        src._next_open = 0.0
        src.read()
        assert src.ring is not None and src.error == ""  # root's own ring: shown
    finally:
        ring.unlink()


def test_trusted_owners_without_a_daemon(tmp_path):
    cfg = config.defaults()
    assert client.ring_owners(cfg)[0] == {0, os.geteuid()}


CHILD = textwrap.dedent(
    """
    import os, sys
    import numpy as np
    from furuta_rt import config
    from furuta_rt.core import Ring, records
    from furuta_rt.scope import server
    name = sys.argv[1]
    ring = Ring.create(1024, name)
    r = records(1); r["tau"] = 1.0
    ring.push(r[0])
    src = server.Source(config.defaults(), ring_name=name)
    src.read()
    assert src.ring is not None, src.error
    os.truncate("/dev/shm" + name, 0)  # as its owner could
    for _ in range(3):
        recs, lost = src.read()
        assert len(recs) == 0
    print("ALIVE", src.error)
    ring.unlink()
    """
)


def test_a_ring_truncated_under_the_scope_is_dropped_without_sigbus():
    name = f"/furuta-rt-scopetrunc-{os.getpid()}"
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, name], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    if os.path.exists(f"/dev/shm{name}"):
        os.unlink(f"/dev/shm{name}")
    assert proc.returncode != -signal.SIGBUS, "killed by SIGBUS"
    assert proc.returncode == 0, proc.stderr
    assert "ALIVE" in proc.stdout and "truncated" in proc.stdout


@pytest.mark.parametrize(
    "bind, host, origin, ok",
    [
        ("127.0.0.1", "127.0.0.1:8080", None, True),
        ("127.0.0.1", "127.0.0.1:8080", "http://127.0.0.1:8080", True),
        ("127.0.0.1", "localhost:8080", "http://localhost:8080", True),
        ("127.0.0.1", "127.0.0.1:8080", "http://evil.example", False),
        ("127.0.0.1", "127.0.0.1:8080", "http://127.0.0.1:9999", False),
        ("127.0.0.1", "evil.example:8080", "http://evil.example:8080", False),  # rebinding
        ("127.0.0.1", "127.0.0.1:9999", None, False),
        ("127.0.0.1", None, None, False),
        ("127.0.0.1", "127.0.0.1:8080", "null", False),
        ("0.0.0.0", "192.168.1.5:8080", "http://192.168.1.5:8080", True),
        ("0.0.0.0", "rebind.example:8080", "http://rebind.example:8080", False),
        ("192.168.1.5", "192.168.1.5:8080", None, True),
        ("192.168.1.5", "10.0.0.1:8080", None, False),
        ("::1", "[::1]:8080", "http://[::1]:8080", True),
    ],
)
def test_origin_and_host_are_the_scopes_own(bind, host, origin, ok):
    assert (guard.host_ok(host, bind, 8080) and guard.origin_ok(origin, host)) is ok


def test_the_websocket_refuses_a_foreign_origin(tmp_path):
    pytest.importorskip("aiohttp")
    import asyncio

    import aiohttp
    from aiohttp import web

    async def main():
        sc = server.Scope(config.defaults(), status=lambda: {})
        runner = web.AppRunner(sc.app())
        await runner.setup()
        site = web.TCPSite(runner, "127.0.0.1", 0)
        await site.start()
        port = runner.addresses[0][1]
        sc.port = port
        out = {}
        try:
            async with aiohttp.ClientSession() as s:
                url = f"http://127.0.0.1:{port}/ws"
                for what, hdrs in {
                    "evil": {"Origin": "http://evil.example"},
                    "rebind": {"Host": f"evil.example:{port}"},
                    "own": {"Origin": f"http://127.0.0.1:{port}"},
                }.items():
                    try:
                        ws = await s.ws_connect(url, headers=hdrs)
                        msg = await ws.receive_json(timeout=5)
                        out[what] = msg["type"]
                        await ws.close()
                    except aiohttp.WSServerHandshakeError as e:
                        out[what] = e.status
        finally:
            await runner.cleanup()
        return out

    got = asyncio.run(main())
    assert got == {"evil": 403, "rebind": 403, "own": "meta"}
