"""Who may reach what (issue #10): the log ring cannot be planted, read
writable or truncated by another user and rings of dead runs are reclaimed
(item 1); a runtime directory under a parent someone else controls is
refused and a client talks only to a socket of the daemon's user (item 9);
the control plane cannot be locked out by idle or many clients (item 7).

The tests that act as another user need root (as in CI) and setpriv; they
skip with the reason elsewhere."""

from __future__ import annotations

import json
import os
import shutil
import socket
import stat
import struct
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path

import pytest
from conftest import ROOT
from daemonhelp import Daemon, Notify, write_cfg

from furuta_rt import config
from furuta_rt.core import CoreError, Ring
from furuta_rt.runtime import client, dirs
from furuta_rt.runtime.daemon import DaemonError
from furuta_rt.runtime.server import Access, ControlServer

NB = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]
SYSPY = "/usr/bin/python3"


def need_nobody() -> None:
    if os.geteuid() != 0 or not shutil.which("setpriv") or not os.access(SYSPY, os.X_OK):
        pytest.skip("needs root, setpriv and a system python3 to act as another user")


def as_nobody(code: str, *args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*NB, SYSPY, "-I", "-c", textwrap.dedent(code), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd="/",
    )


def shm(name: str) -> Path:
    return Path("/dev/shm") / name.lstrip("/")


# ---- item 1: the log ring ---------------------------------------------------------------


def test_the_ring_is_made_exclusively_private_and_a_planted_one_is_replaced():
    name = f"/furuta-rt-test-{os.getpid()}-planted"
    p = shm(name)
    fd = os.open(p, os.O_CREAT | os.O_RDWR, 0o666)
    os.fchmod(fd, 0o666)
    os.write(fd, b"x" * 100)
    os.close(fd)
    planted_ino = os.stat(p).st_ino
    r = Ring.create(1024, name)
    try:
        st = os.stat(p)
        assert st.st_ino != planted_ino  # a new segment, not the planted one reused
        assert stat.S_IMODE(st.st_mode) == 0o640 and st.st_uid == os.geteuid()
        head = p.read_bytes()[:28]
        assert struct.unpack_from("<I", head)[0] == 0x474E5246
        assert struct.unpack_from("<i", head, 24)[0] == os.getpid()  # the writer's pid
        assert r.owner_uid == os.geteuid()
    finally:
        r.unlink()
    assert not p.exists()


def test_a_segment_others_may_write_is_not_opened_as_a_ring():
    name = f"/furuta-rt-test-{os.getpid()}-open"
    r = Ring.create(64, name)
    try:
        assert Ring.open(name, consumer=False).owner_uid == os.geteuid()
        os.chmod(shm(name), 0o666)
        with pytest.raises(CoreError, match="group or others may write"):
            Ring.open(name, consumer=False)
    finally:
        r.unlink()


DIES = """
import os, sys
from furuta_rt.core import Ring
Ring.create(64, sys.argv[1])
if len(sys.argv) > 2:  # as a version before the writer's pid was in the header
    fd = os.open("/dev/shm" + sys.argv[1], os.O_RDWR)
    os.pwrite(fd, bytes(4), 24)
os._exit(0)  # as SIGKILL would: no unlink
"""


def test_rings_of_runs_that_died_are_reclaimed():
    dead = f"/furuta-rt-test-{os.getpid()}-dead"
    dead_old = f"/furuta-rt-test-{os.getpid()}-dead-old"
    live = f"/furuta-rt-test-{os.getpid()}-live"
    live_old = f"/furuta-rt-test-{os.getpid()}-live-old"
    subprocess.run([sys.executable, "-c", DIES, dead], check=True, cwd=ROOT, timeout=60)
    subprocess.run([sys.executable, "-c", DIES, dead_old, "old"], check=True, cwd=ROOT, timeout=60)
    assert shm(dead).exists() and shm(dead_old).exists()
    r = Ring.create(64, live)
    r_old = Ring.create(64, live_old)
    fd = os.open(shm(live_old), os.O_RDWR)
    os.pwrite(fd, bytes(4), 24)  # no pid: alive because this process maps it
    os.close(fd)
    try:
        gone = dirs.reclaim_rings()
        for name in (dead, dead_old):
            assert name.lstrip("/") in gone and not shm(name).exists()
        for name in (live, live_old):  # their writer lives
            assert name.lstrip("/") not in gone and shm(name).exists()
    finally:
        r.unlink()
        r_old.unlink()


@pytest.mark.root
@pytest.mark.rt
def test_another_user_can_neither_plant_nor_truncate_the_ring(tmp_path):
    """The issue's reproduction: nobody pre-creates the ring 0666, the daemon
    starts and engages, nobody truncates it (SIGBUS in the RT thread, torque
    left on).  Now the segment is replaced at the start and nobody cannot
    write it."""
    need_nobody()
    cfg_path = write_cfg(tmp_path)
    name = dirs.ring_name(config.load_config(cfg_path))
    p = shm(name)
    plant = as_nobody("import os, sys; os.umask(0); open(sys.argv[1], 'w').close()", str(p))
    assert plant.returncode == 0, plant.stderr
    assert os.stat(p).st_uid == 65534
    d = Daemon(cfg_path, Notify(tmp_path))
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        st = os.stat(p)
        assert st.st_uid == 0 and stat.S_IMODE(st.st_mode) == 0o640
        attack = as_nobody(
            """
            import os, sys
            for flags in (os.O_RDWR, os.O_RDONLY):
                try:
                    fd = os.open(sys.argv[1], flags)
                except OSError as e:
                    print("open", flags, e.errno)
                    continue
                try:
                    os.ftruncate(fd, 0)
                    print("TRUNCATED")
                except OSError as e:
                    print("truncate", e.errno)
            """,
            str(p),
        )
        assert "TRUNCATED" not in attack.stdout, attack.stdout
        time.sleep(0.3)
        assert d.proc.poll() is None and d.status()["state"] == "ENGAGED"
        assert d.stop() == 0
    finally:
        d.kill()
    assert not p.exists()  # unlinked at the stop


# ---- item 9: the runtime directory and the socket -----------------------------------------


def _server(path: Path) -> ControlServer:
    return ControlServer(path, Access(config.defaults()), lambda r: {"ok": True})


def test_a_parent_others_may_write_is_refused(tmp_path):
    parent = tmp_path / "open"
    parent.mkdir()
    os.chmod(parent, 0o777)
    with pytest.raises(DaemonError, match="writable by group or others and not sticky"):
        _server(parent / "run" / "control.sock")


def test_a_sticky_parent_like_tmp_is_accepted(tmp_path):
    parent = tmp_path / "sticky"
    parent.mkdir()
    os.chmod(parent, 0o1777)
    _server(parent / "run" / "control.sock").close()


@pytest.mark.root
def test_a_parent_owned_by_another_user_is_refused(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("needs root to make a directory owned by someone else")
    parent = tmp_path / "theirs"
    parent.mkdir(mode=0o755)
    os.chown(parent, 65534, 65534)
    with pytest.raises(DaemonError, match=r"theirs \(above .*\) belongs to uid 65534"):
        _server(parent / "run" / "control.sock")


FAKE = """
import json, os, socket, sys
s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
s.bind(sys.argv[1])
s.listen(4)
print("listening", flush=True)
s.settimeout(20)
try:
    c, _ = s.accept()
    c.recv(4096)
    c.sendall(json.dumps({"ok": True, "state": "STOPPING"}).encode() + b"\\n")
    print("ANSWERED", flush=True)
except OSError:
    pass
"""


@pytest.mark.root
def test_a_socket_planted_by_another_user_is_refused_by_the_client(tmp_path):
    """The issue's reproduction: nobody moved the runtime directory aside and
    planted a socket; root's `furuta-rt stop` printed "stop: STOPPING", rc 0."""
    need_nobody()
    base = Path(tempfile.mkdtemp(prefix="furuta-rt-fake-", dir="/tmp"))
    try:
        os.chmod(base, 0o755)
        run = base / "run"
        run.mkdir(mode=0o755)
        os.chown(run, 65534, 65534)
        sock = run / "control.sock"
        fake = subprocess.Popen(
            [*NB, SYSPY, "-I", "-c", FAKE, str(sock)],
            text=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd="/",
        )
        try:
            assert fake.stdout.readline().strip() == "listening"
            cfg = write_cfg(tmp_path)
            out = subprocess.run(
                [sys.executable, "-m", "furuta_rt", "stop", "--config", str(cfg)],
                capture_output=True,
                text=True,
                cwd=ROOT,
                timeout=60,
                env={**os.environ, "RUNTIME_DIRECTORY": str(run)},
            )
            assert out.returncode != 0 and "STOPPING" not in out.stdout
            assert "belongs to uid 65534" in out.stderr and "Traceback" not in out.stderr
        finally:
            fake.kill()
            fake.wait(10)
        assert "ANSWERED" not in fake.stdout.read()  # the client never sent its request
        # a daemon that really runs as that user is trusted when the config says so
        cfgd = config.load_config(cfg, ["daemon.user=nobody"])
        assert dirs.trusted_socket_owner(sock, cfgd) == 65534 if sock.exists() else True
    finally:
        shutil.rmtree(base, ignore_errors=True)


# ---- item 7: the control plane cannot be locked out ---------------------------------------


class ServerThread:
    def __init__(self, path: Path, **attrs) -> None:
        self.srv = ControlServer(
            path, Access(config.defaults()), lambda r: {"ok": True, "status": {"state": "DISARMED"}}
        )
        for k, v in attrs.items():
            setattr(self.srv, k, v)
        self.path = path
        self._stop = False
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self) -> None:
        while not self._stop:
            self.srv.poll(0.01)

    def close(self) -> None:
        self._stop = True
        self.t.join(5)
        self.srv.close()


def test_held_idle_connections_do_not_lock_out_a_client(tmp_path):
    st = ServerThread(tmp_path / "run" / "control.sock")
    idle = []
    try:
        for _ in range(ControlServer.HARD_MAX_CLIENTS + 44):  # more than it ever serves
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.connect(str(st.path))
            idle.append(s)
        time.sleep(ControlServer.EVICT_IDLE_S + 0.3)
        for _ in range(3):  # again and again: an authorised client is always served
            reply = client.request_at(st.path, {"cmd": "status"})
            assert reply["status"]["state"] == "DISARMED"
        served = [c for c in st.srv.conns.values() if not c.close_when_sent]
        assert st.srv.evicted >= 3 and len(served) <= ControlServer.HARD_MAX_CLIENTS
    finally:
        for s in idle:
            s.close()
        st.close()


def test_an_idle_client_is_closed_after_the_timeout(tmp_path):
    st = ServerThread(tmp_path / "run" / "control.sock", IDLE_TIMEOUT_S=0.3)
    try:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(str(st.path))
        s.settimeout(3)
        t0 = time.monotonic()
        assert s.recv(10) == b""  # closed by the server
        assert 0.25 < time.monotonic() - t0 < 2.5
        assert st.srv.dropped_idle == 1
        s.close()
    finally:
        st.close()


@pytest.fixture
def polled(tmp_path):
    """(a control server that the test polls itself and that answers status,
    its socket path, the client sockets the test opens: closed after)."""
    path = tmp_path / "run" / "control.sock"
    srv = ControlServer(
        path, Access(config.defaults()), lambda r: {"ok": True, "status": {"state": "DISARMED"}}
    )
    socks: list = []
    yield srv, path, socks
    for s in socks:
        s.close()
    srv.close()


def connected(path: Path, socks: list) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(str(path))
    socks.append(s)
    return s


def test_a_client_whose_request_waits_unread_is_not_evicted(polled):
    """MAX_CLIENTS connections, idle for longer than EVICT_IDLE_S as the
    server saw them, then one more connects and only then do they send their
    requests (a busy server, which has not read them yet): every one is
    answered, none evicted.  (Eviction by the server's view alone closed
    connections whose request waited unread, and their clients saw
    "Connection reset by peer": 91 of 200 in a CI run on a loaded VM.)"""
    srv, path, socks = polled
    for _ in range(ControlServer.MAX_CLIENTS):
        connected(path, socks)
    for _ in range(4):
        srv.poll(0.0)
    assert len(srv.conns) == ControlServer.MAX_CLIENTS
    time.sleep(ControlServer.EVICT_IDLE_S + 0.1)
    connected(path, socks)
    for s in socks:
        s.sendall(b'{"cmd": "status"}\n')
    for _ in range(20):
        srv.poll(0.01)
    for s in socks:
        s.settimeout(2)
        assert json.loads(s.makefile("rb").readline())["ok"] is True
    assert srv.evicted == 0


def test_a_client_that_left_makes_the_room_and_nobody_is_evicted(polled):
    """MAX_CLIENTS idle connections, the oldest of which has hung up unseen:
    a newcomer takes its place, and no client that is still there is cut off."""
    srv, path, socks = polled
    for _ in range(ControlServer.MAX_CLIENTS):
        connected(path, socks)
        srv.poll(0.0)  # accepted one by one: the first is the oldest
    time.sleep(ControlServer.EVICT_IDLE_S + 0.1)
    socks.pop(0).close()
    late = connected(path, socks)
    late.sendall(b'{"cmd": "status"}\n')
    for _ in range(10):
        srv.poll(0.01)
    late.settimeout(2)
    assert json.loads(late.makefile("rb").readline())["ok"] is True
    assert srv.evicted == 0 and len(srv.conns) == ControlServer.MAX_CLIENTS


def test_two_hundred_concurrent_clients_are_all_answered(tmp_path):
    st = ServerThread(tmp_path / "run" / "control.sock")
    results: list = []

    def one() -> None:
        try:
            results.append(client.request_at(st.path, {"cmd": "status"})["ok"])
        except client.ClientError as e:
            results.append(f"ClientError: {e}")
        except Exception as e:  # what the issue saw: BlockingIOError
            results.append(f"{type(e).__name__}: {e}")

    try:
        threads = [threading.Thread(target=one) for _ in range(200)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
    finally:
        st.close()
    assert results.count(True) == 200, [r for r in results if r is not True][:3]


def test_a_full_backlog_is_retried_then_said_so(tmp_path, monkeypatch):
    monkeypatch.setattr(client, "BACKLOG_RETRY_S", 0.3)
    path = tmp_path / "full.sock"
    lst = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    lst.bind(str(path))
    lst.listen(0)  # and never accepts
    held = []
    try:
        for _ in range(8):  # fill the backlog
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.setblocking(False)
            try:
                s.connect(str(path))
            except BlockingIOError:
                s.close()
                break
            held.append(s)
        t0 = time.monotonic()
        with pytest.raises(client.ClientError, match="backlog stayed full"):
            client.request_at(path, {"cmd": "status"}, timeout_s=1.0)
        assert time.monotonic() - t0 >= 0.25
    finally:
        for s in held:
            s.close()
        lst.close()


@pytest.mark.rt
def test_the_cli_is_served_while_a_hundred_idle_clients_hold_the_daemon(tmp_path):
    d = Daemon(write_cfg(tmp_path), Notify(tmp_path))
    idle = []
    try:
        sock = str(Path(os.environ["RUNTIME_DIRECTORY"]) / "control.sock")
        for _ in range(100):
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.connect(sock)
            idle.append(s)
        time.sleep(0.3)
        out = d.cli("status", "--json")
        assert json.loads(out.stdout)["state"] == "DISARMED"
        assert d.cli("arm").returncode == 0 and d.cli("disarm").returncode == 0
        assert d.cli("stop").returncode == 0
        assert d.proc.wait(20) == 0
    finally:
        for s in idle:
            s.close()
        d.kill()


def test_the_client_trusts_root_and_itself_without_daemon_user(tmp_path):
    path = tmp_path / "run" / "control.sock"
    srv = _server(path)
    try:
        # not even resolved when not needed
        cfg = config.replace(config.defaults(), {"daemon.user": "no-such-user-here"})
        assert dirs.trusted_socket_owner(path, cfg) == os.geteuid()
    finally:
        srv.close()


@pytest.mark.root
def test_a_non_root_daemon_refuses_a_ring_another_user_planted():
    """In the sticky /dev/shm only the owner can remove a segment: a daemon
    that is not root cannot reclaim one planted by someone else, and says so
    instead of writing into it."""
    need_nobody()
    name = f"/furuta-rt-test-{os.getpid()}-theirs"
    p = shm(name)
    plant = as_nobody("import os, sys; os.umask(0); open(sys.argv[1], 'w').close()", str(p))
    assert plant.returncode == 0, plant.stderr
    try:
        code = (
            "import sys\nfrom furuta_rt.core import CoreError, Ring\n"
            "try:\n    Ring.create(64, sys.argv[1])\nexcept CoreError as e:\n"
            "    print(e)\n    sys.exit(3)\n"
        )
        out = subprocess.run(
            [
                "setpriv",
                "--reuid=65533",
                "--regid=65533",
                "--clear-groups",
                sys.executable,
                "-c",
                code,
                name,
            ],
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=60,
            env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"},
        )
        if out.returncode not in (0, 3):
            pytest.skip(f"the package cannot run as uid 65533 here: {out.stderr[-200:]}")
        assert out.returncode == 3 and "another user made it" in out.stdout
        assert os.stat(p).st_uid == 65534 and os.stat(p).st_size == 0  # untouched
    finally:
        p.unlink()
