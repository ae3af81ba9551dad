"""A client that cannot reach a daemon gets a message naming the socket and
what to do, never a traceback: no daemon, a path that is no socket, a path
too long for a Unix socket, a peer that answers something else."""

from __future__ import annotations

import socket
import threading

from click.testing import CliRunner

from furuta_rt.cli import main


def invoke(*args: str):
    return CliRunner().invoke(main, list(args))


def test_no_daemon_says_how_to_point_at_one(tmp_path):
    res = invoke("status", "--socket", str(tmp_path / "control.sock"))
    assert res.exit_code == 1 and "--socket" in res.output and "Traceback" not in res.output


def test_a_path_too_long_or_not_a_socket_is_a_message(tmp_path):
    res = invoke("arm", "--socket", "/" + "x" * 200)
    assert res.exit_code == 1 and "too long" in res.output
    f = tmp_path / "plain"
    f.write_text("")
    res = invoke("get", "--socket", str(f))
    assert res.exit_code == 1 and str(f) in res.output


def test_a_peer_that_is_not_a_daemon_is_named(tmp_path):
    path = str(tmp_path / "other.sock")
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    srv.bind(path)
    srv.listen(1)

    def answer():
        c, _ = srv.accept()
        c.recv(1024)
        c.sendall(b"HTTP/1.0 400 nonsense\n")
        c.close()

    t = threading.Thread(target=answer)
    t.start()
    res = invoke("status", "--socket", path)
    t.join(5)
    srv.close()
    assert res.exit_code == 1 and "not a furuta-rt reply" in res.output
