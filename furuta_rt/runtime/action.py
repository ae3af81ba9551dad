"""The action slot (csrc/action.h): the shared memory through which an agent
outside the daemon writes the torque FR_CTRL_EXTERNAL applies in the tick.

The daemon makes it (:func:`create_for`, when ``controller.kind`` is
``external``) next to its log ring, mode 0600: only the daemon's user (and
root) can open it, which is the control socket's rule at its strictest (an
unprivileged user gets no way in; ``daemon.allow_users`` may arm, not write
torque).  A client opens it (:meth:`ActionSlot.open`), refusing a segment
that is not owned by the daemon's user, claims it as its one writer and
writes actions (:meth:`ActionSlot.write`)."""

from __future__ import annotations

import errno
import hashlib
import os
import time
from typing import Any, Optional, Set

from furuta_rt.config.types import Config
from furuta_rt.core import CoreError, check, ffi, lib
from furuta_rt.runtime import dirs

#: not the log ring's prefix: dirs.reclaim_rings reads those as rings
PREFIX = "/furuta-act-"


def slot_name(cfg: Config) -> str:
    """The slot's POSIX shared-memory name, unique to the runtime directory."""
    h = hashlib.sha1(str(dirs.runtime_dir(cfg).resolve()).encode()).hexdigest()[:12]
    return PREFIX + h


def wanted(cfg: Config) -> bool:
    """The daemon makes a slot when it runs the external kind."""
    return bool(cfg.controller.kind == "external")


class ActionSlot:
    """One mapping of the slot (the daemon's, or a writer's)."""

    def __init__(self, ptr: Any, name: Optional[str], owner: bool, owner_uid: int) -> None:
        self._ptr = ffi.gc(ptr, lib.fr_action_close)
        self.name = name
        self.owner = owner
        self.owner_uid = owner_uid
        self._pid = 0

    @classmethod
    def create(cls, name: Optional[str] = None) -> ActionSlot:
        out = ffi.new("fr_action_slot **")
        rc = lib.fr_action_create(ffi.NULL if name is None else name.encode(), out)
        if rc == lib.FR_ESYS and ffi.errno == errno.EEXIST:
            raise CoreError(
                f"create action slot {name}",
                rc,
                f"/dev/shm{name} exists and cannot be removed: another user made it; "
                "remove it as root",
            )
        check(rc, f"create action slot {name or '(private)'}", "check /dev/shm is writable")
        return cls(out[0], name, True, os.geteuid())

    @classmethod
    def open(cls, name: str, trusted: Set[int]) -> ActionSlot:
        """Open the daemon's slot to write it; its owner must be in trusted
        (root, this user, daemon.user)."""
        out = ffi.new("fr_action_slot **")
        uid = ffi.new("uint32_t *")
        rc = lib.fr_action_open(name.encode(), out, uid)
        if rc == lib.FR_ESTATE:
            raise FileNotFoundError(
                f"no action slot {name}: the daemon is not running, or runs a controller "
                "other than controller.kind: external"
            )
        if rc == lib.FR_ESYS and ffi.errno == errno.EACCES:
            raise PermissionError(
                f"permission denied on the action slot /dev/shm{name}: only the "
                "daemon's user (or root) may write torque"
            )
        check(
            rc,
            f"open action slot {name}",
            "the segment is not a furuta-rt action slot of this version, or group or "
            "others may access it (then it is not the daemon's)",
        )
        slot = cls(out[0], name, False, int(uid[0]))
        if slot.owner_uid not in trusted:
            raise PermissionError(
                f"the action slot /dev/shm{name} belongs to uid {slot.owner_uid}, not to "
                "the daemon's user: refusing to write torque into it"
            )
        return slot

    def claim(self) -> None:
        """Become the slot's one writer (a dead writer's claim is taken over)."""
        pid = os.getpid()
        holder = ffi.new("int32_t *")
        expect = 0
        for _ in range(3):
            if lib.fr_action_claim(self._ptr, pid, expect, holder) == lib.FR_OK:
                self._pid = pid
                return
            if dirs.pid_alive(int(holder[0])):
                raise RuntimeError(
                    f"the action slot {self.name} is written by process {holder[0]}: "
                    "one agent at a time; stop that one first"
                )
            expect = int(holder[0])
        raise RuntimeError(f"could not claim the action slot {self.name}; retry")

    def release(self) -> None:
        if self._pid:
            lib.fr_action_release(self._ptr, self._pid)
            self._pid = 0

    def write(self, tau_nm: float) -> int:
        """One action: the torque (N·m) from the next tick on; its count."""
        return int(lib.fr_action_write(self._ptr, float(tau_nm), time.monotonic_ns()))

    @property
    def acked(self) -> int:
        """The count of the action the tick took last."""
        return int(lib.fr_action_acked(self._ptr))

    @property
    def ptr(self) -> Any:
        return self._ptr

    def unlink(self) -> None:
        if self.owner and self.name:
            lib.fr_action_unlink(self.name.encode())
            self.name = None


def create_for(cfg: Config, loop: Any) -> Optional[ActionSlot]:
    """The daemon: make the slot and attach it to the loop (before the RT
    thread starts) when the config runs the external kind; else None."""
    if not wanted(cfg):
        return None
    slot = ActionSlot.create(slot_name(cfg))
    lib.fr_loop_attach_action(loop._ptr, slot.ptr)
    loop._action = slot  # the loop's C side points into it: keep it mapped
    return slot
