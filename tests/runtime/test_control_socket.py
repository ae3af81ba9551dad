"""The control socket server in-process: a refused client still gets to
send its request and read why it was refused."""

from __future__ import annotations

import json
import socket
import threading
import time

from furuta_rt import config
from furuta_rt.runtime.server import Access, ControlServer


def test_a_refused_client_reads_the_refusal_after_sending(tmp_path, monkeypatch):
    monkeypatch.setattr(Access, "allows", lambda self, peer: False)
    path = tmp_path / "run" / "control.sock"
    srv = ControlServer(path, Access(config.defaults()), lambda r: {"ok": True})
    done = threading.Event()

    def serve():
        while not done.is_set():
            srv.poll(0.01)

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        c = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        c.settimeout(5)
        c.connect(str(path))
        time.sleep(0.3)  # the server has accepted, refused and answered by now
        c.sendall(b'{"cmd": "status"}\n')  # no EPIPE: the server still reads
        reply = json.loads(c.makefile().readline())
        assert reply["ok"] is False and "permission denied" in reply["error"]
        assert c.recv(10) == b""  # and then it closes
        c.close()
    finally:
        done.set()
        t.join(2)
        srv.close()
