"""The loop's CPU given to the loop: a host setting for a link rig (root).

What it does, for one CPU (the loop's, ``loop.cpu``), and what undoes it:

1. The kernel's unbound workqueues go on that CPU
   (``/sys/devices/virtual/workqueue/cpumask``).  Every byte through a tty,
   a pseudo-terminal's or a USB serial adapter's, reaches the reader through
   an unbound kernel worker (``flush_to_ldisc`` on a normal-priority
   ``kworker/u*``); on a CPU where only our SCHED_FIFO threads run it runs as
   soon as the tick sleeps, elsewhere it waits behind whatever runs there.
2. The kernel threads that may run anywhere and are not real-time (kdamond,
   khugepaged, kswapd, kcompactd, the RCU grace-period threads, ...) move off
   that CPU.  On a kernel without preemption of kernel code
   (``Dynamic Preempt: none`` in dmesg, as on the VMs we measure on) such a
   thread holds its CPU until it yields, SCHED_FIFO threads included: kdamond
   held the loop's CPU for over 0.9 ms 35 times in 30 s (docs/link-protocol.md,
   "Timing").  Threads bound to one CPU (``ksoftirqd/0``, ``kworker/0:*``)
   cannot move and stay.

User processes are left where they are: a process moved and put back would
leave its children, started meanwhile, on the narrower set.  (kthreadd is
moved, so a kernel thread it starts while isolated keeps the narrower set
after the undo; kernel threads come and go with the work, and the kernel
re-binds the per-CPU ones itself.)  On a rig keep
them off the loop's CPU with ``isolcpus=`` or systemd's ``CPUAffinity=``.

``isolate`` returns a :class:`Saved`, which :func:`restore` undoes and which
round-trips through JSON (``furuta-rt hw isolate --undo`` reads it back from
the state file).  A thread is put back only while it is still the kernel
thread of that name: a pid reused meanwhile is left alone.  The roots and the
affinity calls are parameters so tests run on a made-up ``/proc``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Optional, Set, Tuple

PF_KTHREAD = 0x00200000  # include/linux/sched.h
RT_POLICIES = (1, 2, 6)  # SCHED_FIFO, SCHED_RR, SCHED_DEADLINE
WQ_MASK = Path("sys/devices/virtual/workqueue/cpumask")

GetAffinity = Callable[[int], Set[int]]
SetAffinity = Callable[[int, Set[int]], None]


class IsolateError(RuntimeError):
    """The host refused a setting; the message says which and what to do."""


@dataclass(frozen=True)
class Saved:
    """What :func:`isolate` changed, to put back."""

    cpu: int
    workqueue_mask: str  # the mask as read, hex
    threads: Tuple[Tuple[int, str, Tuple[int, ...]], ...]  # pid, comm, old CPUs
    stayed: Tuple[str, ...]  # movable by policy, but the kernel refused

    def to_json(self) -> str:
        return json.dumps(
            {
                "cpu": self.cpu,
                "workqueue_mask": self.workqueue_mask,
                "threads": [list(t[:2]) + [list(t[2])] for t in self.threads],
                "stayed": list(self.stayed),
            }
        )

    @staticmethod
    def from_json(text: str) -> Saved:
        d = json.loads(text)
        return Saved(
            cpu=int(d["cpu"]),
            workqueue_mask=str(d["workqueue_mask"]),
            threads=tuple((int(p), str(c), tuple(int(x) for x in m)) for p, c, m in d["threads"]),
            stayed=tuple(str(s) for s in d.get("stayed", [])),
        )


def cpumask(cpus: Set[int]) -> str:
    """The kernel's hex form of a CPU set: 32-bit groups, the highest first,
    joined by commas (a group over 8 digits is refused with EOVERFLOW)."""
    bits = sum(1 << c for c in cpus)
    groups = []
    while True:
        groups.append(f"{bits & 0xFFFFFFFF:x}")
        bits >>= 32
        if not bits:
            break
    return ",".join(reversed(groups))


def _stat(proc: Path, pid: int) -> Optional[Tuple[str, int, int]]:
    """comm, flags and scheduling policy of /proc/<pid>/stat, None if gone
    (or not the shape the kernel writes)."""
    try:
        text = (proc / str(pid) / "stat").read_text()
        comm = text[text.index("(") + 1 : text.rindex(")")]  # a comm may hold ")"
        rest = text[text.rindex(")") + 2 :].split()  # from field 3, the state
        return comm, int(rest[9 - 3]), int(rest[41 - 3])
    except (OSError, ValueError, IndexError):
        return None


def kernel_threads(proc: Path) -> List[Tuple[int, str]]:
    """pid and name of every kernel thread that is not real-time."""
    out = []
    for d in proc.iterdir():
        if not d.name.isdigit():
            continue
        st = _stat(proc, int(d.name))
        if st and st[1] & PF_KTHREAD and st[2] not in RT_POLICIES:
            out.append((int(d.name), st[0]))
    return sorted(out)


def isolate(
    cpu: int,
    root: Path = Path("/"),
    getaff: GetAffinity = os.sched_getaffinity,
    setaff: SetAffinity = os.sched_setaffinity,
) -> Saved:
    """Give `cpu` to the loop (module docstring); raises IsolateError, with
    nothing left changed, when the workqueue mask cannot be written."""
    wq = root / WQ_MASK
    try:
        old_mask = wq.read_text().strip()
        wq.write_text(cpumask({cpu}) + "\n")
    except OSError as e:
        raise IsolateError(
            f"cannot put the unbound workqueues on CPU {cpu} ({wq}: {e.strerror}); "
            "run as root, with a CPU this machine has"
        ) from None
    moved: List[Tuple[int, str, Tuple[int, ...]]] = []
    stayed: List[str] = []
    try:
        for pid, comm in kernel_threads(root / "proc"):
            try:
                mask = set(getaff(pid))
            except OSError:
                continue  # ended meanwhile
            rest = mask - {cpu}
            if not rest or rest == mask:
                continue  # bound to the loop's CPU alone, or not on it
            try:
                setaff(pid, rest)
            except OSError:  # a per-CPU or pinned kernel thread (PF_NO_SETAFFINITY)
                stayed.append(comm)
                continue
            moved.append((pid, comm, tuple(sorted(mask))))
    except BaseException:  # Ctrl-C, or anything unforeseen: leave nothing changed
        restore(Saved(cpu, old_mask, tuple(moved), ()), root, setaff)
        raise
    return Saved(cpu, old_mask, tuple(moved), tuple(sorted(set(stayed))))


def restore(
    saved: Saved,
    root: Path = Path("/"),
    setaff: SetAffinity = os.sched_setaffinity,
) -> List[str]:
    """Undo `saved`; returns the names of the threads put back."""
    (root / WQ_MASK).write_text(saved.workqueue_mask + "\n")
    back = []
    for pid, comm, mask in saved.threads:
        st = _stat(root / "proc", pid)
        if not st or st[0] != comm or not st[1] & PF_KTHREAD:
            continue  # ended, or its pid is someone else's now
        try:
            setaff(pid, set(mask))
        except OSError:
            continue
        back.append(comm)
    return back


def summary(saved: Saved) -> Dict[str, object]:
    """What a bench or the command prints of it."""
    return {
        "cpu": saved.cpu,
        "workqueue_mask_before": saved.workqueue_mask,
        "kernel_threads_moved": sorted({c for _, c, _ in saved.threads}),
        "kernel_threads_refused": list(saved.stayed),
    }
