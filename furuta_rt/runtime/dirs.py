"""Where a daemon keeps its socket, shared memory and logs.

As systemd sets them: $RUNTIME_DIRECTORY (socket, shared-memory names) and
$LOGS_DIRECTORY (run logs) override the config's directories; the defaults
work for a user without root."""

from __future__ import annotations

import hashlib
import os
import pwd
import stat
import struct
from pathlib import Path
from typing import Iterable, List, Optional, Set

from furuta_rt.config.types import Config

SOCKET_NAME = "control.sock"


def _env_dir(name: str) -> str:
    # systemd may list several directories separated by ':'; ours is the first
    return os.environ.get(name, "").split(":")[0]


def runtime_dir(cfg: Config) -> Path:
    env = _env_dir("RUNTIME_DIRECTORY")
    if env:
        return Path(env)
    if cfg.daemon.runtime_dir:
        return Path(cfg.daemon.runtime_dir).expanduser()
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg:
        return Path(xdg) / "furuta-rt"
    return Path(f"/tmp/furuta-rt-{os.getuid()}")


def log_dir(cfg: Config) -> Path:
    env = _env_dir("LOGS_DIRECTORY")
    if env:
        return Path(env)
    if cfg.log.dir:
        return Path(cfg.log.dir).expanduser()
    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "furuta-rt" / "runs"


def _owner_name(uid: int) -> str:
    try:
        return f"uid {uid} ({pwd.getpwuid(uid).pw_name})"
    except KeyError:
        return f"uid {uid}"


def check_parents(path: Path, owners: Iterable[int]) -> None:
    """As sshd's StrictModes: every directory above ``path`` (on the path as
    given and on its real path) must belong to root or one of ``owners``,
    and may be writable by group or others only when sticky (as /tmp), or
    whoever may write it can move ``path`` aside and put their own there."""
    trusted: Set[int] = {0, *owners}
    chains = [Path(os.path.abspath(path)), Path(os.path.realpath(path))]
    seen: Set[Path] = set()
    for chain in chains:
        for d in chain.parents:
            if d in seen:
                continue
            seen.add(d)
            st = os.lstat(d)
            if stat.S_ISLNK(st.st_mode):
                continue  # who may replace the link: its own parent, checked next
            if st.st_uid not in trusted:
                raise PermissionError(
                    f"{d} (above {path}) belongs to {_owner_name(st.st_uid)}, who could move "
                    f"{path} aside and put their own in its place; use a directory whose "
                    "parents belong to root (e.g. /run/furuta-rt under systemd) or to this "
                    "user, or set daemon.runtime_dir"
                )
            if st.st_mode & 0o022 and not st.st_mode & stat.S_ISVTX:
                raise PermissionError(
                    f"{d} (above {path}) is writable by group or others and not sticky (mode "
                    f"{stat.S_IMODE(st.st_mode):04o}): anyone who may write it could replace "
                    f"{path}; chmod go-w it (or +t) or set daemon.runtime_dir"
                )


def ensure_private_dir(path: Path) -> Path:
    """Create path (0750) if missing; refuse one that another user owns or
    may write to (e.g. a /tmp/furuta-rt-UID someone else made first), since
    whoever controls the directory controls the socket in it; and refuse
    one under a parent someone else controls (check_parents)."""
    path.mkdir(parents=True, exist_ok=True, mode=0o750)
    check_parents(path, {os.geteuid()})
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise PermissionError(
            f"{path} is not a plain directory; remove it or set daemon.runtime_dir"
        )
    if st.st_uid != os.geteuid():
        raise PermissionError(
            f"{path} belongs to uid {st.st_uid}, not to this user "
            f"({os.geteuid()}); remove it or set daemon.runtime_dir"
        )
    if st.st_mode & 0o022:
        raise PermissionError(
            f"{path} is writable by group or others (mode "
            f"{stat.S_IMODE(st.st_mode):04o}); chmod go-w it or set "
            "daemon.runtime_dir"
        )
    return path


def socket_path(cfg: Config) -> Path:
    return runtime_dir(cfg) / SOCKET_NAME


def daemon_uid(cfg: Config) -> Optional[int]:
    """The uid of ``daemon.user`` (a name or a uid), None if not set."""
    user = cfg.daemon.user
    if not user:
        return None
    if str(user).isdigit():
        return int(user)
    try:
        return pwd.getpwnam(str(user)).pw_uid
    except KeyError:
        raise PermissionError(f"daemon.user: no user {user!r} on this machine") from None


def trusted_socket_owner(path: Path, cfg: Config) -> int:
    """Before a client talks to ``path``: the socket, its directory and the
    directories above must belong to the daemon's user (root, this user, or
    ``daemon.user``), or a process of someone else may be answering in the
    daemon's name.  Returns the owner's uid; PermissionError says what is
    wrong.  FileNotFoundError if there is no socket."""
    st = os.lstat(path)
    if not stat.S_ISSOCK(st.st_mode):
        raise PermissionError(f"{path} is not a socket")
    owner = st.st_uid
    if owner not in (0, os.geteuid()) and owner != daemon_uid(cfg):
        raise PermissionError(
            f"the control socket {path} belongs to {_owner_name(owner)}, not to the daemon's "
            "user (root, you, or daemon.user): someone else may have put it there; check "
            "who owns the runtime directory, or set daemon.user to the user the daemon runs as"
        )
    dst = os.lstat(path.parent)
    if dst.st_uid != owner or dst.st_mode & 0o022:
        raise PermissionError(
            f"the runtime directory {path.parent} belongs to {_owner_name(dst.st_uid)} (mode "
            f"{stat.S_IMODE(dst.st_mode):04o}), not privately to the socket's owner "
            f"{_owner_name(owner)}: someone else may have put the socket there"
        )
    check_parents(path.parent, {owner})
    return owner


SHM_DIR = Path("/dev/shm")
RING_PREFIX = "furuta-rt-"
_RING_MAGIC = 0x474E5246  # csrc/ring.h: 'FRNG'; writer_pid at offset 24


def pid_alive(pid: int) -> bool:
    """A process with this pid exists (ours or another user's)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _mapped_rings(shm_dir: Path) -> Optional[Set[str]]:
    """The ring segments some process maps (from /proc/*/maps), None if that
    cannot be known."""
    prefix = str(shm_dir / RING_PREFIX)
    seen: Set[str] = set()
    try:
        procs = [d for d in os.listdir("/proc") if d.isdigit()]
    except OSError:
        return None
    for pid in procs:
        try:
            with open(f"/proc/{pid}/maps", "rb") as f:
                for line in f:
                    i = line.find(prefix.encode())
                    if i >= 0:
                        seen.add(line[i:].split()[0].decode(errors="replace"))
        except OSError:
            continue  # gone, or not ours to read (then not ours to reclaim either)
    return seen


def reclaim_rings(shm_dir: Path = SHM_DIR) -> List[str]:
    """Unlink the log rings of runs that died (SIGKILL, a crash: nothing ran
    their unlink): this user's segments whose writer process is gone (its pid
    is in the header), or, for a segment of a version without that field,
    that no process maps.  Returns their names."""
    out: List[str] = []
    mapped: Optional[Set[str]] = None
    for p in sorted(shm_dir.glob(RING_PREFIX + "*")):
        try:
            fd = os.open(p, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
        except OSError:
            continue
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode) or st.st_uid != os.geteuid():
                continue
            head = os.pread(fd, 28, 0)
        except OSError:
            continue
        finally:
            os.close(fd)
        if len(head) < 28:
            continue
        magic = struct.unpack_from("<I", head, 0)[0]
        (pid,) = struct.unpack_from("<i", head, 24)
        if magic != _RING_MAGIC or pid < 0 or (pid > 0 and pid_alive(pid)):
            continue
        if pid == 0:  # written before the header had the writer's pid
            if mapped is None:
                mapped = _mapped_rings(shm_dir)
            if mapped is None or str(p) in mapped:
                continue
        try:
            os.unlink(p)
            out.append(p.name)
        except OSError:
            pass
    return out


def ring_name(cfg: Config) -> str:
    """A POSIX shared-memory name unique to the runtime directory."""
    h = hashlib.sha1(str(runtime_dir(cfg).resolve()).encode()).hexdigest()[:12]
    return f"/furuta-rt-{h}"
