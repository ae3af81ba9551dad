"""The live Foxglove stream (issue 26, item 3): `furuta-rt foxglove` serves
the running daemon's ring over foxglove.websocket.v1 with the MCAP export's
channels and schemas; a WebSocket client subscribes and gets the values the
log has; garbage from a client and a port in use are a message, and the
daemon runs on untouched."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

pytest.importorskip("foxglove")
pytest.importorskip("websockets")

from fxclient import SUBPROTOCOLS, Client, start_server  # noqa: E402
from scope.scopehelp import Daemon, latest_log, write_cfg  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

from furuta_rt import config  # noqa: E402
from furuta_rt.core import Ring  # noqa: E402
from furuta_rt.runtime import client, dirs, exports, foxglove_live  # noqa: E402

TOPICS = ["/arm", "/pendulum", "/torque", "/loop"]


@pytest.mark.rt
def test_a_client_subscribes_and_gets_the_logged_values(tmp_path):
    d = Daemon(write_cfg(tmp_path), tmp_path)
    fx = None
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        fx, port = start_server(d.cfg)
        c = Client(port)
        c.handshake(TOPICS + ["/events"])
        assert c.server_info.get("capabilities", []) == []  # read-only: nothing to publish to
        got = c.collect(1000)
        # a client sending garbage: the server goes on, the other client too
        with connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS) as bad:
            for junk in ("garbage{", json.dumps({"op": "publish", "x": 1}), b"\xff\x00\x01"):
                try:
                    bad.send(junk)
                except Exception:
                    break
        more = c.collect(100)
        c.close()
        assert d.status()["state"] == "ENGAGED"  # the daemon untouched
        # a second server on the same port: a message, exit 1
        p2 = subprocess.run(
            [sys.executable, "-m", "furuta_rt", "foxglove", "--config", d.cfg, "--port", str(port)],
            capture_output=True, text=True, cwd=ROOT, timeout=60,
        )  # fmt: skip
        assert p2.returncode == 1 and "in use" in p2.stderr and "Traceback" not in p2.stderr
        assert d.status()["state"] == "ENGAGED"
    finally:
        if fx is not None:
            fx.send_signal(signal.SIGINT)
            fx.wait(10)
        assert d.stop() == 0
    out, err = fx.communicate(timeout=10)
    assert fx.returncode == 0, err
    # nothing the daemon wrote was missed by the server (a slow client may lose
    # messages to the SDK's per-client backlog: its loss, never the server's)
    assert " 0 overwritten before they could be read" in out, out
    assert len(more["/loop"]) == 100, "no messages after the garbage"
    run = latest_log()
    by_tick = {int(r["tick"]): r for r in run.records}
    loop = got["/loop"]
    assert len(loop) == 1000
    ticks = [m["tick"] for _, m in loop]
    assert all(b > a for a, b in zip(ticks, ticks[1:]))  # in order
    # one time origin for every channel: log time = origin + tick * period
    origin = loop[0][0] - loop[0][1]["tick"] * 1_000_000
    assert all(t == origin + m["tick"] * 1_000_000 for t, m in loop)

    def tick_at(t):
        assert (t - origin) % 1_000_000 == 0
        return (t - origin) // 1_000_000

    for t, m in loop:
        r = by_tick[m["tick"]]
        assert m["t"] == float(r["t"]) and m["overruns"] == int(r["overruns"])
        assert m["wake_latency_us"] == r["wake_latency_ns"] / 1e3
    n = 0
    for t, m in got["/pendulum"]:
        r = by_tick[tick_at(t)]
        assert m["q2_m"] == float(r["q2_m"]) and m["dq2_est"] == float(r["dq2_est"])
        n += 1
    for t, m in got["/torque"]:
        assert m["tau"] == float(by_tick[tick_at(t)]["tau"])
    for t, m in got["/arm"]:
        r = by_tick[tick_at(t)]
        assert m["q1_m"] == float(r["q1_m"]) and m["qd1"] == float(r["qd1"])
    assert n > 0
    # the schemas are the MCAP export's, channel by channel
    vals = exports.mcap_values(run.records, 1e-3)
    for topic, title, fields in exports.MCAP_GROUPS:
        ch = c.channels[topic]
        assert ch["encoding"] == "json" and ch["schemaName"] == title
        assert json.loads(ch["schema"]) == json.loads(exports.mcap_schema(title, fields, vals))


def test_the_layout_uses_only_the_exported_channels_and_fields():
    layout = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    fields = {t: set(fs) for t, _, fs in exports.MCAP_GROUPS}
    fields["/events"] = {"event", "wall_time", "tick", "cause"}
    paths = []

    def walk(v):
        if isinstance(v, dict):
            for k, x in v.items():
                if k in ("value", "topicPath") and isinstance(x, str) and x.startswith("/"):
                    paths.append(x)
                walk(x)
        elif isinstance(v, list):
            for x in v:
                walk(x)

    walk(layout["configById"])
    assert len(paths) >= 8
    for p in paths:
        topic, _, rest = p.partition(".")
        assert topic in fields, p
        if rest:
            assert rest.split(".")[0].split("[")[0] in fields[topic], p


def _fake_daemon_socket(cfg) -> socket.socket:
    """A control socket of this user where the daemon's would be (the trusted
    owner the ring's is compared with)."""
    path = dirs.socket_path(cfg)
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(path))
    return s


def test_the_ring_of_a_run_of_this_user_is_served():
    """`furuta-rt run` serves no control socket: its ring (this user's) is
    served; so is a daemon's beside its socket."""
    cfg = config.defaults()
    ring = Ring.create(64, dirs.ring_name(cfg))
    warned = []
    live = foxglove_live.LiveStream(cfg, port=0, warn=warned.append)
    try:
        assert live.poll() == 0 and live.ring is not None and not warned
        live.ring = None
        sock = _fake_daemon_socket(cfg)
        try:
            assert live.poll() == 0 and live.ring is not None and not warned
        finally:
            sock.close()
    finally:
        live.close()
        ring.unlink()


@pytest.mark.root
@pytest.mark.parametrize("with_socket", [True, False])
def test_a_ring_of_another_user_is_refused(with_socket):
    """As `log dump --live` (client.live_records): a ring under the daemon's
    name that belongs to another user than the daemon's socket (or, with no
    socket, than root, this user or daemon.user) is refused, said once, and
    never served; the daemon's own ring then is."""
    if os.geteuid() != 0:
        pytest.skip("needs root to give the ring to another user")
    cfg = config.defaults()
    name = dirs.ring_name(cfg)
    shm = Path("/dev/shm") / name.lstrip("/")
    ring = Ring.create(64, name)
    os.chown(shm, 65534, 65534)  # planted by uid 65534
    sock = _fake_daemon_socket(cfg) if with_socket else None
    warned = []
    live = foxglove_live.LiveStream(cfg, port=0, warn=warned.append)
    try:
        for _ in range(3):
            assert live.poll() == 0 and live.ring is None
        assert len(warned) == 1, warned
        assert f"refusing the log ring {name}: it belongs to uid 65534" in warned[0]
        assert (f"daemon's user (uid {os.geteuid()})" in warned[0]) == with_socket
        os.chown(shm, os.geteuid(), os.getegid())
        assert live.poll() == 0 and live.ring is not None  # the daemon's user's: served
        assert live.refused is None and len(warned) == 1
    finally:
        live.close()
        if sock is not None:
            sock.close()
        ring.unlink()


@pytest.mark.root
def test_log_dump_live_refuses_a_ring_of_another_user():
    """The same check in client.live_records (`log dump --live`)."""
    if os.geteuid() != 0:
        pytest.skip("needs root to give the ring to another user")
    cfg = config.defaults()
    name = dirs.ring_name(cfg)
    ring = Ring.create(64, name)
    os.chown(Path("/dev/shm") / name.lstrip("/"), 65534, 65534)
    sock = _fake_daemon_socket(cfg)
    try:
        with pytest.raises(client.ClientError, match="belongs to uid 65534"):
            next(client.live_records(cfg, 0.1, ring_name=name))
    finally:
        sock.close()
        ring.unlink()


FX_TRUNC = """
import os, sys
from furuta_rt import config
from furuta_rt.core import Ring, records
from furuta_rt.runtime import foxglove_live
name = sys.argv[1]
ring = Ring.create(1024, name)
r = records(1); r["tau"] = 1.0
ring.push(r[0])
warned = []
live = foxglove_live.LiveStream(config.defaults(), port=0, ring_name=name, warn=warned.append)
live.poll()
assert live.ring is not None, warned
ring.push(r[0])
os.truncate("/dev/shm" + name, 0)  # as its owner could
for _ in range(3):
    assert live.poll() == 0
print("ALIVE", warned)
live.close()
ring.unlink()
"""


def test_a_ring_truncated_under_the_server_is_dropped_without_sigbus():
    """The scope's guard (client.ring_intact before every read), here too."""
    name = f"/furuta-rt-fxtrunc-{os.getpid()}"
    proc = subprocess.run(
        [sys.executable, "-c", FX_TRUNC, name], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    if os.path.exists(f"/dev/shm{name}"):
        os.unlink(f"/dev/shm{name}")
    assert proc.returncode != -signal.SIGBUS, "killed by SIGBUS"
    assert proc.returncode == 0, proc.stderr
    assert "ALIVE" in proc.stdout and "was truncated; not read" in proc.stdout


@pytest.mark.root
def test_every_observer_follows_one_ring_owner_rule():
    """The scope, `log dump --live` and this server ask client.ring_owners:
    beside a control socket of another user, even this user's ring is not
    shown (the scope used to fall back to root, this user or daemon.user);
    the same refusal words everywhere."""
    from furuta_rt.scope import server as scope_server

    if os.geteuid() != 0:
        pytest.skip("needs root to give the socket to another user")
    cfg = config.defaults()
    name = dirs.ring_name(cfg)
    ring = Ring.create(64, name)
    sock = _fake_daemon_socket(cfg)
    os.chown(dirs.socket_path(cfg), 65534, 65534)
    warned = []
    live = foxglove_live.LiveStream(cfg, port=0, warn=warned.append)
    try:
        with pytest.raises(client.ClientError, match="refusing to talk to") as e:
            client.ring_owners(cfg)
        assert live.poll() == 0 and live.ring is None and str(e.value) in warned[0]
        src = scope_server.Source(cfg, ring_name=name)
        src.read()
        assert src.ring is None and src.error == str(e.value)
        with pytest.raises(client.ClientError, match="refusing to talk to"):
            client.observe_ring(cfg, name)
    finally:
        live.close()
        sock.close()
        os.unlink(dirs.socket_path(cfg))
        ring.unlink()
