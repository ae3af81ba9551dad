"""`furuta-rt hw isolate`: the loop's CPU given to the loop and given back,
on a made-up /proc and sysfs with the affinity calls injected (the real ones
need root and change the whole machine), plus the parse of the real /proc."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Dict, Set

import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt.cli import main as cli
from furuta_rt.runtime import isolate as iso

KTHREAD = iso.PF_KTHREAD


def stat_line(pid: int, comm: str, flags: int, policy: int) -> str:
    """A /proc/<pid>/stat line: 52 fields, flags the 9th, policy the 41st."""
    f = ["0"] * 52
    f[0], f[1], f[2], f[8], f[40] = str(pid), f"({comm})", "S", str(flags), str(policy)
    return " ".join(f) + "\n"


class Host:
    """A made-up machine: /proc, the workqueue mask, and affinities."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.aff: Dict[int, Set[int]] = {}
        self.pinned: Set[int] = set()  # PF_NO_SETAFFINITY: the kernel says EINVAL
        self.calls: list = []
        wq = root / iso.WQ_MASK
        wq.parent.mkdir(parents=True)
        wq.write_text("3\n")

    def proc(self, pid: int, comm: str, cpus: Set[int], kthread: bool = True, policy: int = 0):
        d = self.root / "proc" / str(pid)
        d.mkdir(parents=True, exist_ok=True)
        (d / "stat").write_text(stat_line(pid, comm, KTHREAD if kthread else 0x400100, policy))
        self.aff[pid] = set(cpus)

    def getaff(self, pid: int) -> Set[int]:
        if pid not in self.aff:
            raise ProcessLookupError(3, "No such process")
        return set(self.aff[pid])

    def setaff(self, pid: int, cpus: Set[int]) -> None:
        self.calls.append((pid, set(cpus)))
        if pid in self.pinned:
            raise OSError(22, "Invalid argument")
        self.aff[pid] = set(cpus)

    def mask(self) -> str:
        return (self.root / iso.WQ_MASK).read_text().strip()


@pytest.fixture
def host(tmp_path: Path) -> Host:
    h = Host(tmp_path)
    h.proc(2, "kthreadd", {0, 1})
    h.proc(15, "rcu_preempt", {0, 1})
    h.proc(18, "migration/0", {0}, policy=1)  # SCHED_FIFO, bound: never touched
    h.proc(30, "irq/24-fast", {0, 1}, policy=1)  # a real-time IRQ thread: left alone
    h.proc(14, "ksoftirqd/0", {0})  # bound to the loop's CPU: cannot move
    h.proc(24, "ksoftirqd/1", {1})  # not on the loop's CPU
    h.proc(343, "kdamond.0", {0, 1})
    h.proc(41, "khugepaged", {0, 1})
    h.proc(60, "kthrd_pinned", {0, 1})
    h.pinned.add(60)
    h.proc(900, "python", {0, 1}, kthread=False)  # a user process: left alone
    h.proc(77, "kworker/u8:3-ev (x) y", {0, 1})  # a comm with spaces and ")": parsed whole
    h.pinned.add(77)
    (tmp_path / "proc" / "self").mkdir()  # not a pid
    return h


def test_isolate_moves_only_movable_kernel_threads_off_the_cpu(host: Host) -> None:
    saved = iso.isolate(0, host.root, host.getaff, host.setaff)
    assert host.mask() == "1"  # the unbound workqueues on CPU 0 alone
    assert saved.workqueue_mask == "3"
    moved = {pid for pid, _, _ in saved.threads}
    assert moved == {2, 15, 343, 41}
    for pid in moved:
        assert host.aff[pid] == {1}
    assert host.aff[18] == {0} and host.aff[30] == {0, 1}  # real-time: untouched
    assert host.aff[900] == {0, 1}  # the user process: untouched
    assert host.aff[14] == {0} and host.aff[24] == {1}
    assert saved.stayed == ("kthrd_pinned", "kworker/u8:3-ev (x) y")
    touched = {pid for pid, _ in host.calls}
    assert touched == moved | {60, 77}
    s = iso.summary(saved)
    assert s["kernel_threads_refused"] == ["kthrd_pinned", "kworker/u8:3-ev (x) y"]
    assert "kdamond.0" in s["kernel_threads_moved"]


def test_isolate_cpu1_writes_its_mask(host: Host) -> None:
    saved = iso.isolate(1, host.root, host.getaff, host.setaff)
    assert host.mask() == "2"
    assert host.aff[343] == {0} and host.aff[24] == {1}  # ksoftirqd/1 bound: stays
    assert saved.cpu == 1


def test_restore_puts_back_what_it_moved_but_not_a_reused_pid(host: Host) -> None:
    saved = iso.isolate(0, host.root, host.getaff, host.setaff)
    # meanwhile khugepaged ended and its pid is a user process now; kdamond ended
    host.proc(41, "bash", {1}, kthread=False)
    (host.root / "proc" / "343" / "stat").unlink()
    (host.root / "proc" / "343").rmdir()
    saved = iso.Saved.from_json(saved.to_json())  # through the state file
    back = iso.restore(saved, host.root, host.setaff)
    assert host.mask() == "3"
    assert sorted(back) == ["kthreadd", "rcu_preempt"]
    assert host.aff[2] == {0, 1} and host.aff[15] == {0, 1}
    assert host.aff[41] == {1}  # the new owner of pid 41 is not "put back"


def test_unwritable_mask_is_a_clear_error_and_nothing_moves(host: Host) -> None:
    wq = host.root / iso.WQ_MASK
    wq.unlink()
    wq.mkdir()  # writing it fails (EISDIR), as a non-root write fails (EACCES)
    with pytest.raises(iso.IsolateError, match="run as root"):
        iso.isolate(0, host.root, host.getaff, host.setaff)
    assert host.calls == []


def test_cpumask_is_the_kernels_32_bit_groups() -> None:
    assert iso.cpumask({0}) == "1"
    assert iso.cpumask({1}) == "2"
    assert iso.cpumask({32}) == "1,0"
    assert iso.cpumask({0, 33}) == "2,1"
    assert iso.cpumask({70}) == "40,0,0"


def test_isolate_cpu32_writes_the_grouped_mask(host: Host) -> None:
    host.proc(5, "kswapd0", {0, 32})
    iso.isolate(32, host.root, host.getaff, host.setaff)
    assert host.mask() == "1,0"  # not "100000000", which the kernel refuses
    assert host.aff[5] == {0}


def test_an_interruption_midway_puts_back_what_was_done(host: Host) -> None:
    real = host.setaff

    def setaff(pid: int, cpus: Set[int]) -> None:
        if pid == 343:  # the third thread in pid order
            raise KeyboardInterrupt
        real(pid, cpus)

    with pytest.raises(KeyboardInterrupt):
        iso.isolate(0, host.root, host.getaff, setaff)
    assert host.mask() == "3"
    assert host.aff[2] == {0, 1} and host.aff[15] == {0, 1} and host.aff[41] == {0, 1}


def test_an_odd_stat_line_is_skipped(host: Host) -> None:
    (host.root / "proc" / "15" / "stat").write_text("15 (rcu_preempt S 0\n")
    saved = iso.isolate(0, host.root, host.getaff, host.setaff)
    assert 15 not in {pid for pid, _, _ in saved.threads} and host.aff[15] == {0, 1}


def test_the_real_proc_parses() -> None:
    threads = dict((c, p) for p, c in iso.kernel_threads(Path("/proc")))
    if "kthreadd" not in threads:
        pytest.skip("no kernel threads visible here (a PID namespace of its own)")
    assert threads.get("kthreadd") == 2  # the kernel threads' parent
    assert os.getpid() not in threads.values()  # a user process is not one
    assert not any(c.startswith("migration/") for c in threads)  # SCHED_FIFO


def fake(monkeypatch: pytest.MonkeyPatch, host: Host) -> None:
    """The command on the made-up machine (four CPUs)."""
    from furuta_rt.cli import isolatecmd

    monkeypatch.setattr(isolatecmd, "cpu_count", lambda: 4)
    real_iso, real_restore = iso.isolate, iso.restore
    monkeypatch.setattr(
        iso, "isolate", lambda cpu: real_iso(cpu, host.root, host.getaff, host.setaff)
    )
    monkeypatch.setattr(iso, "restore", lambda s: real_restore(s, host.root, host.setaff))


def test_command_isolates_refuses_a_second_time_and_undoes(
    host: Host, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake(monkeypatch, host)
    state = host.root / "isolate.json"
    r = CliRunner().invoke(cli, ["hw", "isolate", "--cpu", "0", "--state", str(state)])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["cpu"] == 0 and host.mask() == "1"
    r2 = CliRunner().invoke(cli, ["hw", "isolate", "--cpu", "0", "--state", str(state)])
    assert r2.exit_code == 1 and "isolated already" in r2.output
    assert iso.Saved.from_json(state.read_text()).workqueue_mask == "3"  # the real "before"
    r3 = CliRunner().invoke(cli, ["hw", "isolate", "--undo", "--state", str(state)])
    assert r3.exit_code == 0, r3.output
    assert host.mask() == "3" and host.aff[343] == {0, 1} and not state.exists()
    r4 = CliRunner().invoke(cli, ["hw", "isolate", "--undo", "--state", str(state)])
    assert r4.exit_code == 1 and "nothing to undo" in r4.output


def test_command_takes_the_cpu_from_the_config(host: Host, monkeypatch: pytest.MonkeyPatch) -> None:
    fake(monkeypatch, host)
    state = host.root / "isolate.json"
    link = str(CONFIGS / "rig" / "link-emulated.yaml")  # loop.cpu: 0
    r = CliRunner().invoke(cli, ["hw", "isolate", "--config", link, "--state", str(state)])
    assert r.exit_code == 0, r.output
    assert host.mask() == "1"


@pytest.mark.parametrize(
    "args, says",
    [
        ([], "give --cpu N or --config FILE"),
        (["--config", str(CONFIGS / "paper" / "fl-fast.yaml")], "loop.cpu is -1"),
        (["--cpu", "4"], "this machine has CPUs 0-3"),
    ],
)
def test_command_refuses_what_it_cannot_do(
    host: Host, monkeypatch: pytest.MonkeyPatch, args: list, says: str
) -> None:
    fake(monkeypatch, host)
    r = CliRunner().invoke(cli, ["hw", "isolate", "--state", str(host.root / "s.json"), *args])
    assert r.exit_code == 2 and says in r.output, r.output
    assert host.mask() == "3" and host.calls == []


def test_command_that_cannot_write_its_state_leaves_nothing_changed(
    host: Host, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake(monkeypatch, host)
    state = host.root / "no" / "such" / "dir" / "isolate.json"
    r = CliRunner().invoke(cli, ["hw", "isolate", "--cpu", "0", "--state", str(state)])
    assert r.exit_code == 1 and "nothing left changed" in r.output, r.output
    assert host.mask() == "3" and host.aff[343] == {0, 1}


def test_command_with_a_corrupt_state_file_says_so(
    host: Host, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake(monkeypatch, host)
    state = host.root / "isolate.json"
    state.write_text("{not json")
    r = CliRunner().invoke(cli, ["hw", "isolate", "--undo", "--state", str(state)])
    assert r.exit_code == 1 and "cannot read" in r.output and "by hand" in r.output, r.output
    assert "Traceback" not in r.output
