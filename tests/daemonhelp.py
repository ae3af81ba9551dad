"""A daemon on the simulated rig in a subprocess, with a real NOTIFY_SOCKET,
and the CLI in a subprocess: what the daemon, scope and export tests share."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml
from conftest import ROOT

from furuta_rt.cli.common import load
from furuta_rt.engine import logs
from furuta_rt.runtime import client

BASE = {
    "controller": {"kind": "fl"},
    "reference": {"omega_rad_s": 1.0},
    "loop": {"require_realtime": False, "ring_capacity": 16384, "priority": 70},
    # a shared VM can stall the loop for 100+ ms: keep the trips such a stall
    # can cause out of these tests (the stepped tests cover every limit)
    "safety": {
        "max_consecutive_overruns": 0,
        "heartbeat_timeout_s": 2.0,
        "jump_limit_rad": 0.0,
        "dq1_limit_rad_s": 0.0,
        "dq2_limit_rad_s": 0.0,
        "q2_limit_rad": 0.75,
    },
    "arming": {"catch_hold_s": 0.05},
    "log": {"flush_interval_s": 0.05},
}


def write_cfg(tmp_path: Path, name: str = "daemon.yaml", **over) -> Path:
    cfg = json.loads(json.dumps(BASE))
    for k, v in over.items():
        cfg.setdefault(k, {}).update(v)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(cfg))
    return p


def cli(
    *args: str, check: bool = True, timeout: float = 60, env=None
) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, "-m", "furuta_rt", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env=env,
    )
    if check:
        assert proc.returncode == 0, (args, proc.stdout, proc.stderr)
    return proc


class Notify:
    """A real NOTIFY_SOCKET, read continuously as systemd does."""

    def __init__(self, tmp_path: Path) -> None:
        self.path = tempfile.mktemp(prefix="notify-", suffix=".sock", dir=tmp_path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.1)
        self.messages: list = []
        self.times: list = []  # monotonic arrival time of each message
        self._done = False
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        while not self._done:
            try:
                m = self.sock.recv(4096).decode()
                self.times.append(time.monotonic())
                self.messages.append(m)
            except socket.timeout:
                continue
            except OSError:
                return

    def poll(self) -> list:
        return list(self.messages)

    def seen(self, field: str) -> bool:
        return any(field in m.split("\n") for m in self.poll())

    def wait(self, field: str, timeout: float = 30) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.seen(field):
                return
            time.sleep(0.02)
        raise AssertionError(f"no {field} in {self.messages}")


class Daemon:
    def __init__(self, cfg_path: Path, notify: Notify, extra_env=None) -> None:
        self.cfg = str(cfg_path)
        env = {
            **os.environ,
            "NOTIFY_SOCKET": notify.path,
            "WATCHDOG_USEC": "1000000",
            **(extra_env or {}),
        }
        self.env = env
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "furuta_rt", "daemon", "--config", self.cfg],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.notify = notify
        try:
            notify.wait("READY=1")
        except AssertionError:
            self.proc.kill()
            out, err = self.proc.communicate()
            raise AssertionError(f"daemon did not get ready: {err}")

    def cli(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        return cli(*args, "--config", self.cfg, check=check, env=self.env)

    def status(self) -> dict:
        """The daemon's status over its socket, from this process: a
        `furuta-rt status` process would take a second or more to start on
        a loaded VM, longer than some of the windows the tests look into
        (the CLI's own output is tested through `cli`)."""
        return client.status(load(self.cfg, full=False))

    def request(self, cmd: str, **fields) -> dict:
        """A request over the socket (as `furuta-rt CMD` sends it), its reply."""
        return client.request(load(self.cfg, full=False), cmd, **fields)

    def wait_state(self, state: str, timeout: float = 15) -> dict:
        end = time.monotonic() + timeout
        st = {}
        while time.monotonic() < end:
            st = self.status()
            if st["state"] == state:
                return st
            time.sleep(0.05)
        raise AssertionError(f"state {st.get('state')} != {state}: {st}")

    def stop(self, sig=signal.SIGTERM, timeout: float = 30) -> int:
        self.proc.send_signal(sig)
        return self.proc.wait(timeout)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


def latest_log() -> logs.RunLog:
    runs = logs.list_runs(os.environ["LOGS_DIRECTORY"])
    assert runs, "no run log written"
    return logs.read_run(runs[-1])
