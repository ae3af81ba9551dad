"""Helpers of the scope, export and log-study tests: a daemon on the
simulated rig (as tests/test_daemon.py starts it) and the CLI in a subprocess."""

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
from typing import Any, Dict, List, Optional

import yaml
from conftest import ROOT

BASE: Dict[str, Any] = {
    "controller": {"kind": "fl"},
    "reference": {"omega_rad_s": 1.0},
    "loop": {"require_realtime": False, "ring_capacity": 16384, "priority": 70},
    # a shared VM can stall the loop for 100+ ms: keep the trips such a stall
    # can cause out of these tests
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


def write_cfg(tmp_path: Path, name: str = "daemon.yaml", **over: Dict[str, Any]) -> Path:
    cfg = json.loads(json.dumps(BASE))
    for k, v in over.items():
        cfg.setdefault(k, {}).update(v)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(cfg))
    return p


def cli(*args: str, check: bool = True, timeout: float = 60) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, "-m", "furuta_rt", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    if check:
        assert proc.returncode == 0, (args, proc.stdout, proc.stderr)
    return proc


class Notify:
    """A NOTIFY_SOCKET to see READY=1."""

    def __init__(self, tmp_path: Path) -> None:
        self.path = tempfile.mktemp(prefix="notify-", suffix=".sock", dir=tmp_path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.1)
        self.messages: List[str] = []
        self._done = False
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while not self._done:
            try:
                self.messages.append(self.sock.recv(4096).decode())
            except socket.timeout:
                continue
            except OSError:
                return

    def wait(self, field: str, timeout: float = 30) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(field in m.split("\n") for m in self.messages):
                return
            time.sleep(0.02)
        raise AssertionError(f"no {field} in {self.messages}")


class Daemon:
    def __init__(self, cfg_path: Path, tmp_path: Path) -> None:
        self.cfg = str(cfg_path)
        self.notify = Notify(tmp_path)
        env = {**os.environ, "NOTIFY_SOCKET": self.notify.path}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "furuta_rt", "daemon", "--config", self.cfg],
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            self.notify.wait("READY=1")
        except AssertionError:
            self.proc.kill()
            err = self.proc.communicate()[1]
            raise AssertionError(f"daemon did not get ready: {err}") from None

    def cli(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        return cli(*args, "--config", self.cfg, check=check)

    def status(self) -> Dict[str, Any]:
        return json.loads(self.cli("status", "--json").stdout)

    def wait_state(self, state: str, timeout: float = 15) -> Dict[str, Any]:
        end = time.monotonic() + timeout
        st: Dict[str, Any] = {}
        while time.monotonic() < end:
            st = self.status()
            if st["state"] == state:
                return st
            time.sleep(0.05)
        raise AssertionError(f"state {st.get('state')} != {state}: {st}")

    def stop(self, timeout: float = 30) -> int:
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


def latest_log() -> Any:
    from furuta_rt.runtime import logs

    runs = logs.list_runs(os.environ["LOGS_DIRECTORY"])
    assert runs, "no run log written"
    return logs.read_run(runs[-1])


def start_scope(cfg_path: str, extra: Optional[List[str]] = None) -> tuple:
    """The scope process on a free port; returns (process, url, startup line)."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "scope",
            "--config",
            cfg_path,
            "--port",
            "0",
            *(extra or []),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if "http://" not in line:
        proc.kill()
        raise AssertionError(f"scope did not start: {line!r} {proc.communicate()[1]}")
    url = line.split("http://", 1)[1].split()[0]
    return proc, "http://" + url.rstrip("/"), line
