"""Client commands find the daemon without a config (the runtime directory's
socket, or --socket), say what the daemon runs, and `get` shows its live
config; the daemon logs its socket, state changes and trips to stderr."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import CONFIGS, ROOT

pytestmark = [pytest.mark.rt]

CFG = {
    "controller": {"kind": "fl"},
    "reference": {"omega_rad_s": 1.0},
    "loop": {"require_realtime": False, "ring_capacity": 16384, "priority": 70},
    # a shared VM can stall the loop: keep the trips a stall can cause out
    "safety": {
        "max_consecutive_overruns": 0,
        "heartbeat_timeout_s": 2.0,
        "jump_limit_rad": 0.0,
        "dq1_limit_rad_s": 0.0,
        "dq2_limit_rad_s": 0.0,
    },
    "arming": {"catch_hold_s": 0.05},
}


def cli(*args: str, env=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "furuta_rt", *args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        env=env,
    )


@pytest.fixture
def running(tmp_path):
    cfg = tmp_path / "d.yaml"
    cfg.write_text(yaml.safe_dump(CFG))
    proc = subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "daemon", "--config", str(cfg)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    sock = Path(os.environ["RUNTIME_DIRECTORY"]) / "control.sock"
    end = time.monotonic() + 30
    while time.monotonic() < end and cli("status").returncode != 0:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    yield proc, sock
    if proc.poll() is None:
        proc.kill()
        proc.wait(10)


def test_client_commands_need_no_config(running):
    proc, sock = running
    st = cli("status", "--json")  # the runtime directory's default socket
    assert st.returncode == 0 and json.loads(st.stdout)["state"] == "DISARMED"
    env = {**os.environ, "RUNTIME_DIRECTORY": "/nonexistent"}
    st = cli("status", "--socket", str(sock), env=env)  # or the socket's path
    assert st.returncode == 0 and "controller fl" in st.stdout
    st = cli("status", env=env)
    assert st.returncode == 1 and "--socket" in st.stderr


def test_replies_say_what_the_daemon_runs(running):
    arm = cli("arm", "--config", str(CONFIGS / "paper" / "pid-fast.yaml"))
    assert arm.returncode == 0 and "the daemon runs tau_fl" in arm.stdout
    assert "configures controller pid, but the daemon runs fl" in arm.stderr
    s = cli("set", "controller.fl.kp=3")
    assert s.returncode == 0 and "controller fl" in s.stdout


def test_get_shows_the_live_config(running):
    assert cli("set", "controller.fl.kp=3.5").returncode == 0
    time.sleep(0.2)
    got = cli("get", "controller.fl.kp")
    assert got.returncode == 0 and yaml.safe_load(got.stdout) == 3.5
    whole = yaml.safe_load(cli("get").stdout)
    assert whole["controller"]["fl"]["kp"] == 3.5 and whole["loop"]["priority"] == 70
    bad = cli("get", "controller.fl.kq")
    assert bad.returncode == 1 and "did you mean 'kp'" in bad.stderr


def test_a_runtime_set_out_of_range_is_refused(running):
    s = cli("set", "safety.tau_max_nm=1e300", "reference.amplitude_rad=1e300")
    assert s.returncode == 1 and "<= 100" in s.stderr
    bomb = (
        "{a: &a [1,1,1,1,1,1,1,1,1], "
        + ", ".join(
            f"{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 9) + "]"
            for i in range(8)
        )
        + "}"
    )
    t0 = time.monotonic()
    s = cli("set", f"controller.pid.k_pd={bomb}")
    assert s.returncode == 1 and "alias" in s.stderr
    assert time.monotonic() - t0 < 20
    st = json.loads(cli("status", "--json").stdout)
    assert st["trip_cause"] == "none"  # the supervisor did not stall: no heartbeat trip


def test_the_daemon_logs_to_stderr(running):
    proc, sock = running
    assert cli("arm").returncode == 0
    time.sleep(0.5)
    assert cli("stop").returncode == 0
    proc.wait(30)
    err = proc.stderr.read()
    assert f"INFO: control socket {sock}" in err
    assert "INFO: started: controller fl" in err
    assert "state DISARMED -> ARMED" in err and "INFO: stopped" in err


def test_the_daemon_logs_a_trip_with_its_cause(running):
    proc, _ = running
    assert cli("arm").returncode == 0
    time.sleep(0.5)
    assert cli("sim", "place", "0", "1.2", "0", "0").returncode == 0
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    proc.wait(30)
    err = proc.stderr.read()
    assert "WARNING: TRIPPED: q2_limit" in err, err


def test_the_live_dump_finds_the_daemon_without_a_config(running, tmp_path):
    proc, sock = running
    out = tmp_path / "live.csv"
    env = {**os.environ, "RUNTIME_DIRECTORY": "/nonexistent"}
    d = cli(
        "log",
        "dump",
        "--live",
        "--seconds",
        "0.5",
        "--socket",
        str(sock),
        "--out",
        str(out),
        env=env,
    )
    assert d.returncode == 0, d.stderr
    assert (
        _data(out.read_text()).startswith("tick") and len(_data(out.read_text()).splitlines()) > 10
    )


def test_replies_never_echo_a_request_unbounded(running):
    import socket

    _, sock = running
    for req in (
        {"cmd": "set", "set": ["controller.fl.kp=" + "x" * 50000]},
        {"cmd": "set", "set": ["controller." + "x" * 50000 + "=1"]},
        {"cmd": "sim", "for_s": "x" * 50000},
        {"cmd": "y" * 50000},
    ):
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.settimeout(5)
        s.connect(str(sock))
        s.sendall(json.dumps(req).encode() + b"\n")
        line = s.makefile().readline()
        s.close()
        reply = json.loads(line)
        assert reply["ok"] is False and len(line) < 1000, line[:200]


def _data(csv_text: str) -> str:
    """The CSV without its leading # metadata and units lines."""
    return "".join(ln for ln in csv_text.splitlines(keepends=True) if not ln.startswith("#"))
