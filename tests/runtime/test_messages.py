"""Messages (issue 21): no raw Python text for a bad socket request, `log
ls` on an unreadable directory says so, a pending safety.* change is not
blamed on the reference blend, the scope exits 0 on SIGTERM and SIGINT."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner
from conftest import CONFIGS, ROOT

from furuta_rt.cli import main
from furuta_rt.runtime import changes, simcmd


@pytest.mark.parametrize(
    "req, fragment",
    [
        ({"cmd": "sim", "state": 5}, '"state" must be a list of 4 numbers'),
        ({"cmd": "sim", "disturb": "ab"}, '"disturb" must be a list of 2 numbers'),
        ({"cmd": "sim", "disturb": [0.1, 0.2], "for_s": "x"}, '"for_s" must be a number'),
        ({"cmd": "sim", "stall_s": [1]}, '"stall_s" must be a number'),
    ],
)
def test_a_malformed_sim_request_is_named(req, fragment):
    msg = simcmd.request_error(req)
    assert msg is not None and fragment in msg and "object" not in msg


def test_a_well_formed_sim_request_passes():
    assert simcmd.request_error({"cmd": "sim", "state": [0, 0.1, 0, 0], "for_s": 0.2}) is None


@pytest.mark.rt
def test_over_the_socket_no_python_text(tmp_path):
    from daemonhelp import Daemon, Notify, write_cfg

    from furuta_rt.runtime import client

    d = Daemon(write_cfg(tmp_path), Notify(tmp_path))
    try:
        with pytest.raises(client.ClientError) as e:
            d.request("sim", state=5)
        assert d.stop() == 0
    finally:
        d.kill()
    assert "not iterable" not in str(e.value) and '"state" must be' in str(e.value)


def test_a_pending_safety_change_is_not_blamed_on_the_blend():
    msg = changes.pending_message({"changes": {"safety.q2_limit_rad": 0.4}})
    assert "safety.q2_limit_rad" in msg and "blend" not in msg
    assert "blend" in changes.pending_message({"changes": {"reference.omega_rad_s": 2.0}})


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any directory")
def test_log_ls_on_an_unreadable_directory_says_so_as_a_user(tmp_path, monkeypatch):
    d = tmp_path / "logs"
    d.mkdir()
    d.chmod(0)
    monkeypatch.setenv("LOGS_DIRECTORY", str(d))
    try:
        r = CliRunner().invoke(main, ["log", "ls"])
    finally:
        d.chmod(0o755)
    assert r.exit_code == 1 and "cannot list the log directory" in r.output


@pytest.mark.root
def test_log_ls_on_an_unreadable_directory_says_so(tmp_path):
    """As nobody (root reads everything), as the other access tests do."""
    import shutil

    if os.geteuid() != 0 or not shutil.which("setpriv"):
        pytest.skip("needs root and setpriv to act as another user")
    d = tmp_path / "logs"
    d.mkdir(mode=0o700)
    tmp_path.chmod(0o755)
    proc = subprocess.run(
        ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", sys.executable,
         "-m", "furuta_rt", "log", "ls"],
        capture_output=True, text=True, cwd="/", timeout=60,
        env={**os.environ, "LOGS_DIRECTORY": str(d), "PYTHONPATH": str(ROOT), "HOME": "/"},
    )  # fmt: skip
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "cannot list the log directory" in proc.stderr and "no runs" not in proc.stdout


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_the_scope_exits_0_on_sigterm_and_sigint(tmp_path, sig):
    pytest.importorskip("aiohttp")
    proc = subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "scope", "--config",
         str(CONFIGS / "paper" / "fl-fast.yaml"), "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "furuta-rt scope: http://" in line, proc.stderr.read() if proc.stderr else ""
        time.sleep(0.3)
        proc.send_signal(sig)
        rc = proc.wait(20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 0
