"""--scheduler (issue 21, item 8): the timeout bounds the connect and the
handshake (a listener that accepts and never answers), tls:// ucx:// and
malformed addresses are messages, never a traceback."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading

import pytest
from conftest import CONFIGS, ROOT

from furuta_rt.study import scheduler_addr

pytest.importorskip(
    "distributed", reason="the [cluster] extra (dask[distributed]) is not installed"
)

GRID = "axes:\n  controller.fl.kp: [1.0, 2.0]\n"


def sweep(tmp_path, address: str, timeout: str = "2") -> subprocess.CompletedProcess:
    spec = tmp_path / "spec.yaml"
    spec.write_text(GRID)
    return subprocess.run(
        [sys.executable, "-m", "furuta_rt", "sweep", "--config",
         str(CONFIGS / "paper" / "fl-fast.yaml"), "--spec", str(spec), "--out",
         str(tmp_path / "out"), "--scheduler", address, "--scheduler-timeout", timeout],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip


def test_a_listener_that_never_answers_is_given_up_on(tmp_path):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []
    stop = threading.Event()

    def accept() -> None:
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])  # accepted, never answered
            except OSError:
                pass

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    try:
        proc = sweep(tmp_path, f"tcp://127.0.0.1:{srv.getsockname()[1]}")
    finally:
        stop.set()
        t.join()
        for c in held:
            c.close()
        srv.close()
    assert proc.returncode == 2, proc.stderr
    assert "sent no Dask handshake" in proc.stderr and "Traceback" not in proc.stderr
    assert held  # it did connect: the handshake is what timed out
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "address, fragment",
    [
        ("tls://127.0.0.1:8786", "TLS security configuration"),
        ("ucx://127.0.0.1:8786", "UCX"),
        ("tcp://127.0.0.1:99999", "port 99999"),
        ("tcp://no port here", "not HOST:PORT"),
        ("gopher://x:1", "unknown scheme"),
    ],
)
def test_addresses_this_command_cannot_use_are_messages(tmp_path, address, fragment):
    with pytest.raises(scheduler_addr.AddressError, match=fragment):
        scheduler_addr.parse(address)


@pytest.mark.parametrize("address", ["tls://127.0.0.1:8786", "ucx://127.0.0.1:8786", "tcp://:x"])
def test_the_cli_says_so_without_a_traceback(tmp_path, address):
    proc = sweep(tmp_path, address)
    assert proc.returncode == 2
    assert "--scheduler" in proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
