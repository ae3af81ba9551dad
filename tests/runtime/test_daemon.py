"""The daemon end to end, hardware-free on the sim backend: the control
socket, arming, runtime changes, the live dump, signals and sd_notify, trips
and re-arming, crash-safe logs, bad configs, malformed requests and refused
clients."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import CONFIGS, ROOT
from daemonhelp import BASE, Daemon, Notify, cli, latest_log, write_cfg  # noqa: F401

from furuta_rt.core import lib
from furuta_rt.engine import logs

pytestmark = [pytest.mark.rt]


@pytest.fixture
def daemon(tmp_path):
    made = []

    def start(**over):
        d = Daemon(write_cfg(tmp_path, **over), Notify(tmp_path))
        made.append(d)
        return d

    yield start
    for d in made:
        d.kill()


def test_end_to_end(daemon):
    d = daemon()
    st = d.status()
    assert st["state"] == "DISARMED" and st["loop_state"] == "IDLE"
    assert st["tau"] == 0.0
    assert d.cli("arm").stdout.startswith("arm: ")
    d.wait_state("ENGAGED")
    time.sleep(2.0)
    out = d.cli("set", "controller.fl.kp=3", "reference.amplitude_rad=0.8").stdout
    assert "controller.fl.kp = 3.0" in out and "reference.amplitude_rad = 0.8" in out
    st = d.status()
    assert st["state"] == "ENGAGED" and st["t"] > 1.5
    human = d.cli("status").stdout
    assert "state ENGAGED" in human and "ticks" in human
    live = [
        ln
        for ln in d.cli("log", "dump", "--live", "--seconds", "1").stdout.splitlines()
        if not ln.startswith("#")
    ]  # the metadata and units lines
    assert live[0].startswith("tick,t,q1,q2")
    assert len(live) > 500  # ~1000 ticks in a second
    assert d.stop(signal.SIGTERM) == 0
    d.notify.wait("STOPPING=1", timeout=2)
    assert any("WATCHDOG=1" in m for m in d.notify.messages)
    assert any(m.startswith("STATUS=") or "\nSTATUS=" in m for m in d.notify.messages)

    run = latest_log()
    r = run.records
    assert run.truncated_at is None and run.complete
    assert r["tau"][-1] == 0.0 and r["state"][-1] == 0  # the last record: the zero-torque stop tick
    kinds = [e["event"] for e in run.events]
    assert kinds[0] == "start" and "engage" in kinds and "set" in kinds and kinds[-1] == "stop"
    ev = next(e for e in run.events if e["event"] == "set")
    assert ev["changes"] == {"controller.fl.kp": 3.0, "reference.amplitude_rad": 0.8}
    assert ev["old"] == {"controller.fl.kp": 2.0, "reference.amplitude_rad": 1.0}
    hit = r[r["tick"] == ev["applied_at_tick"]]
    assert len(hit) == 1 and hit["flags"][0] & 2  # one tick took the whole set
    assert run.header["config"]["controller"]["fl"]["kp"] == 2.0
    assert {c["name"] for c in run.header["columns"]} >= {"t", "q1", "tau"}
    assert "versions" in run.header and "start_time" in run.header
    # ls and dump see it
    ls = cli("log", "ls").stdout
    assert "complete" in ls
    dumped = json.loads(
        cli("log", "dump", "latest", "--format", "json", "--from", "1", "--to", "1.5").stdout
    )
    t = np.array(dumped["columns"]["t"])
    assert t.min() >= 1 - 1e-9 and t.max() <= 1.5 + 1e-9 and len(t) > 400


def test_trip_latches_and_needs_rearm(daemon):
    d = daemon()
    d.cli("arm")
    d.wait_state("ENGAGED")
    time.sleep(0.5)
    d.cli("sim", "push", "--tau-pend", "0.6", "--seconds", "0.5")
    st = d.wait_state("TRIPPED", timeout=10)
    cause = st["trip_cause"]
    assert cause == "q2_limit"
    assert st["loop_state"] == "TRIPPED" and st["tau"] == 0.0
    assert "tripped" in d.cli("status").stdout
    d.cli("sim", "place", "0", "0", "0", "0")  # the cause is gone...
    time.sleep(0.5)
    st = d.status()
    assert st["state"] == "TRIPPED" and st["tau"] == 0.0  # ...the latch holds
    d.cli("arm")
    d.wait_state("ENGAGED")
    assert d.stop(signal.SIGINT) == 0
    run = latest_log()
    trips = [e for e in run.events if e["event"] == "trip"]
    assert len(trips) == 1 and trips[0]["cause"] == cause
    r = run.records
    tripped = r[r["state"] == lib.FR_STATE_TRIPPED]
    assert len(tripped) > 100 and (tripped["tau"] == 0).all()


def test_sigkill_leaves_a_readable_log(daemon):
    d = daemon()
    d.cli("arm")
    d.wait_state("ENGAGED")
    time.sleep(1.0)
    d.proc.kill()
    d.proc.wait(10)
    run = latest_log()  # reads up to the last flushed block, no exception
    assert len(run.records) > 500
    assert not run.complete  # no stop event: it was killed
    out = cli("log", "dump", "latest")
    rows = [ln for ln in out.stdout.splitlines() if not ln.startswith("#")]
    assert out.returncode == 0 and len(rows) == len(run.records) + 1
    # a stale socket does not keep the next daemon from starting
    d2 = daemon()
    assert d2.status()["state"] == "DISARMED"


def test_second_sigint_exits_at_once(daemon):
    d = daemon()
    d.cli("arm")
    d.wait_state("ENGAGED")
    d.proc.send_signal(signal.SIGINT)
    d.proc.send_signal(signal.SIGINT)
    assert d.proc.wait(10) in (0, 130)


def test_malformed_requests_get_errors_and_leave_the_loop_alone(daemon):
    d = daemon()
    d.cli("arm")
    before = d.wait_state("ENGAGED")
    path = Path(os.environ["RUNTIME_DIRECTORY"]) / "control.sock"
    bad = [
        b"not json\n",
        b'{"cmd": 5}\n',
        b"[1, 2]\n",
        b'{"cmd": "set", "set": "x"}\n',
        b'{"cmd": "set", "set": ["loop.period_s=0.002"]}\n',
        b'{"cmd": "set", "set": ["controller.fl.kq=1"]}\n',
        b'{"cmd": "sim", "state": [1, 2]}\n',
        b'{"cmd": "bogus"}\n',
        b"\xff\xfe\n",
        b"[" * 30000 + b"]" * 30000 + b"\n",  # RecursionError in the parser
        b'{"cmd": "sim", "for_s": 1' + b"0" * 4000 + b"}\n",
    ]  # OverflowError in float()
    for req in bad:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.settimeout(5)
        s.connect(str(path))
        s.sendall(req)
        reply = json.loads(s.makefile().readline())
        s.close()
        assert reply["ok"] is False and reply["error"], req
    # an oversized request and a client that vanishes mid-line
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(str(path))
    s.sendall(b"{" * 70000)
    s.close()
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(str(path))
    s.sendall(b'{"cmd": "sta')
    s.close()
    after = d.status()
    assert after["state"] == "ENGAGED" and after["ticks"] > before["ticks"]
    assert after["trip_cause"] == "none"
    assert d.stop() == 0


def test_a_client_that_does_not_read_its_replies_stalls_nothing(daemon):
    """Thousands of pipelined requests from a client that never reads: the
    daemon answers what the client lets it, then waits for it without
    blocking; other clients are served and the loop keeps its heartbeat."""
    d = daemon()
    d.cli("arm")
    d.wait_state("ENGAGED")
    path = Path(os.environ["RUNTIME_DIRECTORY"]) / "control.sock"
    flood = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    flood.connect(str(path))
    flood.sendall(b'{"cmd": "status"}\n' * 5000)
    try:
        for _ in range(5):
            t0 = time.monotonic()
            st = d.status()
            assert st["state"] == "ENGAGED" and st["trip_cause"] == "none"
            assert time.monotonic() - t0 < 10
            time.sleep(0.5)  # 2.5 s in all: longer than the 2 s heartbeat timeout
    finally:
        flood.close()
    assert d.status()["state"] == "ENGAGED"
    # a client that sends its requests and shuts its side (nc -N) gets every reply
    half = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    half.settimeout(10)
    half.connect(str(path))
    half.sendall(b'{"cmd": "status"}\n' * 40)
    half.shutdown(socket.SHUT_WR)
    replies = half.makefile().read().splitlines()  # until the daemon closes
    half.close()
    assert len(replies) == 40 and all(json.loads(x)["ok"] for x in replies)
    assert d.stop() == 0


def test_watchdog_stops_while_the_rt_thread_is_stuck(daemon):
    """WATCHDOG=1 on the real notify socket only while ticks advance: the sim
    backend's next read blocks for 2 s (a stuck driver); the pings stop, so
    that systemd's WatchdogSec would kill the service, and resume after.  The
    supervisor itself is not stuck: status is answered meanwhile."""
    d = daemon()
    n = d.notify

    def pings(t0, t1):
        return [
            t
            for t, m in zip(list(n.times), list(n.messages))
            if "WATCHDOG=1" in m.split("\n") and t0 <= t <= t1
        ]

    time.sleep(1.0)
    assert pings(0, time.monotonic())  # pinging while the loop runs
    d.request("sim", stall_s=2.0)  # over the socket: t_stall is within ms of the stall
    t_stall = time.monotonic()
    ticks = d.status()["ticks"]
    time.sleep(1.0)
    t0 = time.monotonic()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as c:
        c.settimeout(5)
        c.connect(str(Path(os.environ["RUNTIME_DIRECTORY"]) / "control.sock"))
        c.sendall(b'{"cmd": "status"}\n')
        st = json.loads(c.makefile().readline())["status"]
    assert time.monotonic() - t0 < 0.5  # answered while the tick is stuck in the read
    assert st["ticks"] - ticks < 500  # stuck (it would have made ~1000)
    time.sleep(2.0)
    assert pings(t_stall + 0.6, t_stall + 1.9) == []
    assert pings(t_stall + 2.1, time.monotonic())  # ticking again, pinging again
    assert d.status()["state"] in ("DISARMED", "TRIPPED")
    assert d.stop() == 0


def test_client_errors_say_what_to_do(tmp_path):
    cfg = write_cfg(tmp_path)
    out = cli("status", "--config", str(cfg), check=False)
    assert (
        out.returncode == 1
        and "no furuta-rt daemon" in out.stderr
        and "is it running" in out.stderr
    )


BAD_CONFIGS = [
    ({"controller": {"kindd": "fl"}}, "controller.kindd", "did you mean 'kind'"),
    ({"loop": {"period_s": 0}}, "loop.period_s", ">= 0.0001"),
    ({"safety": {"q2_limit_rad": 0.8}}, "safety.q2_limit_rad", "arccos(theta4/theta3)"),
    (
        {"controller": {"kind": "ot"}, "safety": {"q2_limit_rad": 0.55}},
        "safety.q2_limit_rad",
        "denominator of G(q2)",
    ),
    ({"controller": {"fl": {"delta2": 5.0}}}, "controller.fl.delta2", "kappa2"),
    ({"experiment": {"window_s": [8, 20]}}, "experiment.window_s", "duration_s"),
    ({"arming": {"catch_q2_rad": 0.76}}, "arming.catch_q2_rad", "q2_limit_rad"),
]


@pytest.mark.parametrize("over, path, fragment", BAD_CONFIGS, ids=[b[1] for b in BAD_CONFIGS])
@pytest.mark.parametrize("command", ["check", "daemon", "run"])
def test_bad_config_is_named_and_nothing_moves(tmp_path, over, path, fragment, command):
    cfg = write_cfg(tmp_path, **over)
    out = cli(command, "--config", str(cfg), check=False, timeout=30)
    assert out.returncode == 2, out.stdout + out.stderr
    text = out.stdout + out.stderr
    assert path in text and fragment in text
    assert "Traceback" not in text
    # nothing started: no control socket, no run log
    assert not (Path(os.environ["RUNTIME_DIRECTORY"]) / "control.sock").exists()
    assert not logs.list_runs(os.environ["LOGS_DIRECTORY"])


def test_untuned_fl_runs_only_when_explicitly_allowed(tmp_path):
    cfg = write_cfg(tmp_path, controller={"fl": {"delta2": 5.0, "allow_untuned": True}})
    out = cli("check", "--config", str(cfg))
    assert "warning: controller.fl.delta2" in out.stdout and "ok" in out.stdout


def test_check_reports_every_problem_and_the_tuning(tmp_path):
    cfg = write_cfg(tmp_path, plant={"substepz": 3}, loop={"period_s": -1})
    out = cli("check", "--config", str(cfg), check=False)
    assert out.returncode == 2
    assert "plant.substepz" in out.stdout and "loop.period_s" in out.stdout
    good = cli("check", "--config", str(CONFIGS / "paper" / "fl-fast.yaml"), "--json")
    j = json.loads(good.stdout)
    assert j["ok"] and j["tuning"]["hurwitz"] is True
    assert j["tuning"]["kappa2"] < 8.0
    t = j["tuning"]
    assert {"kappa1", "kappa2", "A_eigenvalues", "hurwitz", "region_q2_rad"} <= set(t)
    assert (
        all(len(ev) == 2 for ev in t["A_eigenvalues"]) and len(t["A_eigenvalues"]) == 3
    )  # A of eq. (64) is 3 x 3
    assert t["region_q2_rad"] > 0


@pytest.fixture
def open_rundir():
    """A runtime directory that another user can reach (pytest's is 0700)."""
    d = tempfile.mkdtemp(prefix="furuta-rt-sock-", dir="/tmp")
    os.chmod(d, 0o711)
    yield d
    shutil.rmtree(d, ignore_errors=True)


PEER = textwrap.dedent("""
    import json, socket, sys
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.connect(sys.argv[1])
    s.sendall(b'{"cmd": "status"}\\n')
    print(s.makefile().readline().strip())
""")


def peer_request(sock_path: str, uid: int = 65534) -> dict:
    """A client of another uid, in the socket's group (so the file mode lets
    it connect, and only the credential check decides)."""
    py = "/usr/bin/python3"
    if os.geteuid() != 0 or not shutil.which("setpriv") or not os.access(py, os.X_OK):
        pytest.skip("needs root, setpriv and a system python3")
    gid = os.stat(sock_path).st_gid
    proc = subprocess.run(
        [
            "setpriv",
            f"--reuid={uid}",
            f"--regid={uid}",
            f"--groups={gid}",
            py,
            "-I",
            "-c",
            PEER,
            sock_path,
        ],
        capture_output=True,
        text=True,
        timeout=30,
        cwd="/",
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.root
def test_client_with_other_uid_and_gid_is_refused(tmp_path, open_rundir, monkeypatch):
    monkeypatch.setenv("RUNTIME_DIRECTORY", open_rundir)
    d = Daemon(write_cfg(tmp_path), Notify(tmp_path))
    try:
        sock = os.path.join(open_rundir, "control.sock")
        assert oct(os.stat(sock).st_mode & 0o777) == "0o660"
        reply = peer_request(sock)
        assert reply["ok"] is False and "permission denied for uid 65534" in reply["error"]
        assert d.status()["state"] == "DISARMED"  # and the daemon carries on
    finally:
        d.stop()


@pytest.mark.root
def test_client_in_allowed_users_is_served(tmp_path, open_rundir, monkeypatch):
    monkeypatch.setenv("RUNTIME_DIRECTORY", open_rundir)
    d = Daemon(write_cfg(tmp_path, daemon={"allow_users": ["65534"]}), Notify(tmp_path))
    try:
        reply = peer_request(os.path.join(open_rundir, "control.sock"))
        assert reply["ok"] is True and reply["status"]["state"] == "DISARMED"
    finally:
        d.stop()


@pytest.mark.parametrize("isolate", [False, True], ids=["as-shipped", "isolate-lines-on"])
def test_systemd_unit_verifies(tmp_path, isolate):
    exe = shutil.which("systemd-analyze")
    if not exe:
        pytest.skip("systemd-analyze is not installed (.ci/run installs it)")
    bindir = Path(sys.executable).parent
    if not (bindir / "furuta-rt").exists():
        pytest.skip("the furuta-rt console script is not installed next to python")
    unit = (ROOT / "systemd" / "furuta-rt.service").read_text().replace("@BINDIR@", str(bindir))
    if isolate:  # a link rig's lines (furuta-rt hw isolate), commented out as shipped
        assert unit.count("#ExecStartPre=+") == 1 and unit.count("#ExecStopPost=-+") == 1
        unit = unit.replace("#ExecStartPre=+", "ExecStartPre=+")
        unit = unit.replace("#ExecStopPost=-+", "ExecStopPost=-+")
        for line in unit.splitlines():
            if line.startswith(("ExecStartPre=+", "ExecStopPost=-+")):
                argv = line.split("=", 1)[1].lstrip("-+").split()
                state = ["--state", str(tmp_path / "none.json"), "--undo"]
                proc = subprocess.run(argv + state, capture_output=True, text=True, timeout=60)
                assert "nothing to undo" in proc.stderr, proc.stderr  # the command exists
    p = tmp_path / "furuta-rt.service"
    p.write_text(unit)
    proc = subprocess.run([exe, "verify", str(p)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip() == "", proc.stderr  # no warnings either
    for line in (
        "Type=notify",
        "ExecStopPost=",
        "WatchdogSec=",
        "Restart=no",
        "LimitRTPRIO=",
        "LimitMEMLOCK=infinity",
        "SupplementaryGroups=iocard",
        "DevicePolicy=closed",
        "DeviceAllow=/dev/comedi0",
        "DeviceAllow=/dev/cpu_dma_latency",
        "RuntimeDirectory=",
        "LogsDirectory=",
    ):
        assert line in unit
    assert "RestrictRealtime=yes" not in unit


def test_watchdog_pings_only_while_ticks_advance():
    from furuta_rt.runtime.notify import WatchdogGate

    g = WatchdogGate(0.25)
    assert g.due(0.0, 100)  # ticking
    assert not g.due(0.1, 200)  # too soon
    assert g.due(0.3, 300)
    assert not g.due(0.6, 300)  # the RT tick counter is stuck: no ping
    assert not g.due(0.9, 300)  # ...and systemd's WatchdogSec will fire
    assert g.due(1.2, 301)  # moving again
    assert not WatchdogGate(0.0).due(5.0, 1)  # no WATCHDOG_USEC: never
