"""Where the daemon keeps its socket and logs without systemd and without
root, and a runtime directory someone else controls is refused."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from furuta_rt import config
from furuta_rt.runtime import dirs
from furuta_rt.runtime.daemon import DaemonError
from furuta_rt.runtime.server import Access, ControlServer


@pytest.fixture
def no_env(monkeypatch, tmp_path):
    for v in ("RUNTIME_DIRECTORY", "LOGS_DIRECTORY", "XDG_RUNTIME_DIR", "XDG_STATE_HOME"):
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    return tmp_path


def test_defaults_for_a_user_without_root(no_env, monkeypatch):
    cfg = config.defaults()
    assert dirs.runtime_dir(cfg) == Path(f"/tmp/furuta-rt-{os.getuid()}")
    assert dirs.log_dir(cfg) == no_env / "home" / ".local" / "state" / "furuta-rt" / "runs"
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(no_env / "xdg"))
    monkeypatch.setenv("XDG_STATE_HOME", str(no_env / "state"))
    assert dirs.runtime_dir(cfg) == no_env / "xdg" / "furuta-rt"
    assert dirs.log_dir(cfg) == no_env / "state" / "furuta-rt" / "runs"
    cfg = config.replace(
        cfg, {"daemon.runtime_dir": str(no_env / "mine"), "log.dir": str(no_env / "logs")}
    )
    assert dirs.runtime_dir(cfg) == no_env / "mine" and dirs.log_dir(cfg) == no_env / "logs"
    monkeypatch.setenv("RUNTIME_DIRECTORY", "/run/furuta-rt:/run/other")  # systemd's list
    monkeypatch.setenv("LOGS_DIRECTORY", "/var/log/furuta-rt")
    assert dirs.runtime_dir(cfg) == Path("/run/furuta-rt")
    assert dirs.log_dir(cfg) == Path("/var/log/furuta-rt")


def test_the_server_makes_its_directory_private(no_env):
    d = no_env / "xdg" / "furuta-rt"
    srv = ControlServer(d / "control.sock", Access(config.defaults()), lambda r: {"ok": True})
    try:
        assert oct(d.stat().st_mode & 0o777) == "0o750"
        assert oct((d / "control.sock").stat().st_mode & 0o777) == "0o660"
    finally:
        srv.close()


def test_a_directory_others_may_write_is_refused(no_env):
    d = no_env / "open"
    d.mkdir()
    os.chmod(d, 0o777)
    with pytest.raises(DaemonError, match="writable by group or others"):
        ControlServer(d / "control.sock", Access(config.defaults()), lambda r: {"ok": True})
    assert not (d / "control.sock").exists()


@pytest.mark.root
def test_a_directory_of_another_user_is_refused(no_env):
    if os.geteuid() != 0:
        pytest.skip("needs root to make a directory owned by someone else")
    d = no_env / "theirs"
    d.mkdir(mode=0o755)
    os.chown(d, 65534, 65534)
    with pytest.raises(DaemonError, match="belongs to uid 65534"):
        ControlServer(d / "control.sock", Access(config.defaults()), lambda r: {"ok": True})
