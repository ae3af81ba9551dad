"""Where a daemon keeps its socket, shared memory and logs.

As systemd sets them: $RUNTIME_DIRECTORY (socket, shared-memory names) and
$LOGS_DIRECTORY (run logs) override the config's directories; the defaults
work for a user without root."""
from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path
from typing import Any, Dict

Config = Dict[str, Any]
SOCKET_NAME = "control.sock"


def _env_dir(name: str) -> str:
    # systemd may list several directories separated by ':'; ours is the first
    return os.environ.get(name, "").split(":")[0]


def runtime_dir(cfg: Config) -> Path:
    env = _env_dir("RUNTIME_DIRECTORY")
    if env:
        return Path(env)
    if cfg["daemon"]["runtime_dir"]:
        return Path(cfg["daemon"]["runtime_dir"]).expanduser()
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg:
        return Path(xdg) / "furuta-rt"
    return Path(f"/tmp/furuta-rt-{os.getuid()}")


def log_dir(cfg: Config) -> Path:
    env = _env_dir("LOGS_DIRECTORY")
    if env:
        return Path(env)
    if cfg["log"]["dir"]:
        return Path(cfg["log"]["dir"]).expanduser()
    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "furuta-rt" / "runs"


def ensure_private_dir(path: Path) -> Path:
    """Create path (0750) if missing; refuse one that another user owns or
    may write to (e.g. a /tmp/furuta-rt-UID someone else made first), since
    whoever controls the directory controls the socket in it."""
    path.mkdir(parents=True, exist_ok=True, mode=0o750)
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise PermissionError(f"{path} is not a plain directory; remove it or set "
                              "daemon.runtime_dir")
    if st.st_uid != os.geteuid():
        raise PermissionError(f"{path} belongs to uid {st.st_uid}, not to this user "
                              f"({os.geteuid()}); remove it or set daemon.runtime_dir")
    if st.st_mode & 0o022:
        raise PermissionError(f"{path} is writable by group or others (mode "
                              f"{stat.S_IMODE(st.st_mode):04o}); chmod go-w it or set "
                              "daemon.runtime_dir")
    return path


def socket_path(cfg: Config) -> Path:
    return runtime_dir(cfg) / SOCKET_NAME


def ring_name(cfg: Config) -> str:
    """A POSIX shared-memory name unique to the runtime directory."""
    h = hashlib.sha1(str(runtime_dir(cfg).resolve()).encode()).hexdigest()[:12]
    return f"/furuta-rt-{h}"
