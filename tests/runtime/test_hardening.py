"""Hardening from the red-team pass (issue #10): every stopping signal takes
the safe stop (item 2), an output that cannot be zeroed is said to be
unknown and the process exits non-zero without a traceback (item 3), a
stalled loop is seen and its trip named by what happened first (item 6),
and a disk that refuses the log is counted, warned about and the file
marked incomplete (item 11)."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, ROOT
from daemonhelp import Daemon, Notify, latest_log, write_cfg

from furuta_rt import config, params
from furuta_rt.core import Loop, lib
from furuta_rt.engine import logs
from furuta_rt.hw import plant, simboard
from furuta_rt.hw.sim import SimBackend
from furuta_rt.runtime import daemon as dmod
from furuta_rt.runtime.drain import LogThread

SIMCFG = CONFIGS / "rig" / "s626-simulated.yaml"


# ---- item 2: every signal that ends or stops the process stops safely ----------------

#: default action ignore or continue, or not catchable, or a synchronous fault
NOT_STOPPING = {
    "SIGKILL",
    "SIGSTOP",
    "SIGCHLD",
    "SIGCONT",
    "SIGURG",
    "SIGWINCH",
    "SIGSEGV",
    "SIGBUS",
    "SIGILL",
    "SIGFPE",
    "SIGABRT",
    "SIGSYS",
    "SIGTRAP",
    "SIGPIPE",
    "SIGXFSZ",
}  # the last two: ignored, as Python sets them


def test_every_terminating_or_stopping_signal_is_handled():
    expected = set()
    for s in signal.valid_signals():
        try:
            name = signal.Signals(s).name
        except ValueError:  # a real-time signal between SIGRTMIN and SIGRTMAX
            name = f"SIGRT{int(s)}"
        if name not in NOT_STOPPING:
            expected.add(int(s))
    assert len(expected) > 40  # the platform lists its signals, real-time ones too
    assert expected - set(dmod.STOP_SIGNALS) == set()
    assert not {signal.SIGKILL, signal.SIGSTOP, signal.SIGCHLD} & set(dmod.STOP_SIGNALS)
    for ign in (signal.SIGPIPE, signal.SIGXFSZ):
        assert signal.getsignal(ign) == signal.SIG_IGN  # a failing call, not a death


SIGNALS = [
    "SIGHUP",
    "SIGQUIT",
    "SIGUSR1",
    "SIGUSR2",
    "SIGTSTP",
    "SIGTTIN",
    "SIGTTOU",
    "SIGALRM",
    "SIGVTALRM",
    "SIGPROF",
    "SIGXCPU",
    "SIGIO",
    "SIGPWR",
    "SIGRTMIN",
    "SIGRTMAX",
]


@pytest.mark.rt
@pytest.mark.parametrize("name", SIGNALS)
def test_signal_during_a_run_stops_with_zero_torque_and_a_complete_log(tmp_path, name):
    sig = getattr(signal, name)
    d = Daemon(write_cfg(tmp_path), Notify(tmp_path))
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        time.sleep(0.3)
        d.proc.send_signal(sig)
        rc = d.proc.wait(20)
        err = d.proc.stderr.read()
    finally:
        d.kill()
    assert rc == 0, err
    assert "Traceback" not in err
    run = latest_log()
    assert run.complete, run.events[-3:]
    req = [e for e in run.events if e["event"] == "stop_requested"]
    assert req and req[0]["reason"] == signal.Signals(sig).name
    stop = [e for e in run.events if e["event"] == "stop"][-1]
    last = run.records[-1]
    assert last["tau"] == 0.0 and last["state"] == lib.FR_STATE_IDLE
    # no lost records: every tick the loop counted is in the file
    assert stop["ring_drops"] == 0 and len(run.records) == stop["ticks"]
    assert np.all(np.diff(run.records["tick"].astype(np.int64)) >= 1)


def _board_daemon(tmp_path: Path, **safety):
    raw = yaml.safe_load(SIMCFG.read_text())
    raw["safety"].update(
        max_consecutive_overruns=0,
        heartbeat_timeout_s=2.0,
        jump_limit_rad=0.0,
        dq1_limit_rad_s=0.0,
        dq2_limit_rad_s=0.0,
        q2_limit_rad=0.75,
        **safety,
    )
    raw.setdefault("log", {})["flush_interval_s"] = 0.05
    p = tmp_path / "rig.yaml"
    p.write_text(yaml.safe_dump(raw))
    return Daemon(p, Notify(tmp_path))


def board() -> simboard.SimBoard:
    return simboard.SimBoard(simboard.state_path_for("/dev/comedi0"))


def wait_torque(timeout: float = 10) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if board().state().ao_code[0] != 8191:
            return
        time.sleep(0.01)
    raise AssertionError("no torque on the DAC")


@pytest.mark.rt
def test_sighup_of_a_closed_terminal_zeroes_the_board_dac(tmp_path):
    d = _board_daemon(tmp_path)
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        wait_torque()
        d.proc.send_signal(signal.SIGHUP)
        assert d.proc.wait(20) == 0
    finally:
        d.kill()
    st = board().state()
    assert st.ao_code[0] == 8191 and st.tau_nm == 0.0
    assert st.dio_state[0] & 1 == 0  # the charge pump is off too


# ---- item 3: an output that cannot be zeroed is said to be unknown --------------------


@pytest.mark.rt
@pytest.mark.parametrize("fault", ["dac_dead", "vanish"])
def test_persistent_io_failure_says_output_unknown_and_exits_4(tmp_path, fault):
    d = _board_daemon(tmp_path)
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        wait_torque()
        b = board()
        if fault == "dac_dead":  # the DAC write fails in every list, and alone
            b.inject_insn_fail(0, every_list=True)
        else:
            b.inject_vanish()
        st = d.wait_state("TRIPPED")
        end = time.monotonic() + 5
        while not st["output_unknown"] and time.monotonic() < end:
            time.sleep(0.05)
            st = d.status()
        assert st["trip_cause"] == "backend" and st["output_unknown"] is True
        assert st["tau"] != st["tau"]  # NaN: not the 0 it could not write
        text = d.cli("status").stdout
        assert "OUTPUT UNKNOWN" in text
        assert any("OUTPUT UNKNOWN" in m for m in d.notify.poll())
        # the board: the DAC still holds torque; the charge pump stopped with
        # the failing lists, so the amplifier is disabled (docs/safety.md)
        time.sleep(0.2)
        bs = b.state()
        assert bs.ao_code[0] != 8191 and not bs.amp_enabled and bs.tau_nm == 0.0
        d.proc.send_signal(signal.SIGTERM)
        rc = d.proc.wait(30)
        err = d.proc.stderr.read()
    finally:
        d.kill()
    assert rc == 4, err
    assert "OUTPUT UNKNOWN" in err and "Traceback" not in err and "CoreError" not in err
    run = latest_log()
    kinds = [e["event"] for e in run.events]
    assert "output_unknown" in kinds
    assert [e for e in run.events if e["event"] == "stop"][-1]["output_zeroed"] is False
    flagged = run.records["flags"] & lib.FR_RECF_OUTPUT_UNKNOWN
    assert flagged.any() and np.isnan(run.records["tau"][flagged != 0]).all()


def test_output_unknown_in_the_tick_and_cleared_when_the_write_works_again(tmp_path):
    """Deterministic, on the board's ticks clock: every tick retries the zero
    write; once it succeeds the output is known (zero) again."""
    from furuta_rt.hw import s626

    cfg = config.load_config(
        SIMCFG, ["backend.simulated.time_base=ticks", "safety.heartbeat_timeout_s=0"]
    )
    s626.prepare_simulated(cfg, reset=True)
    loop = Loop(
        params.loop_params(cfg), params.safety_params(cfg), s626.S626Backend(s626.s626_params(cfg))
    )
    loop.arm()
    loop.stepped(300)
    b = board()
    b.inject_insn_fail(0, every_list=True)
    r = loop.stepped(50)
    assert loop.output_unknown and loop.trip_cause == "backend"
    assert (r["flags"][1:] & lib.FR_RECF_OUTPUT_UNKNOWN).all()
    b.clear_faults()
    r = loop.stepped(5)
    assert not loop.output_unknown and r["tau"][-1] == 0.0
    assert b.state().ao_code[0] == 8191


# ---- item 6: a stall is seen, and its trip named by what came first -------------------


def test_a_late_tick_trips_overruns_not_the_jump_it_caused():
    cfg = config.load_config(
        CONFIGS / "paper" / "fl-slow.yaml",
        ["safety.max_consecutive_overruns=50", "safety.heartbeat_timeout_s=0"],
    )
    be = SimBackend(plant.plant_params(cfg), cfg.loop.period_s)
    loop = Loop(params.loop_params(cfg), params.safety_params(cfg), be)
    loop.arm()
    loop.stepped(500)
    # one tick 2 s late: 2000 periods pass with the torque held (the plant
    # falls), and the reading after it jumps
    r = loop.stepped(2, wake_late_ns=[2_000_000_000, 0])
    assert abs(r["q2_m"][0] - r["q2"][0]) < 0.01 and abs(r["q2_m"][0]) > 0.5  # it did jump
    assert loop.trip_cause == "overruns"
    assert r["trip_cause"][0] == lib.FR_TRIP_OVERRUN


@pytest.mark.rt
def test_status_says_stalled_and_the_trip_is_overruns(tmp_path):
    d = Daemon(write_cfg(tmp_path, safety={"max_consecutive_overruns": 500}), Notify(tmp_path))
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        # 5 s: long enough that the `status` command, a new process that
        # starts in a second or more on a loaded VM, still asks during it (a
        # 2 s stall had ended and tripped by then in a CI run)
        d.cli("sim", "stall", "--seconds", "5")
        end = time.monotonic() + 4.0
        st = d.status()
        while not st["loop_stalled"] and time.monotonic() < end:
            time.sleep(0.05)
            st = d.status()
        assert st["loop_stalled"] is True and st["stalled_s"] > 0.2
        assert "STALLED" in d.cli("status").stdout
        st = d.wait_state("TRIPPED", timeout=10)
        assert st["trip_cause"] == "overruns" and st["loop_stalled"] is False
        d.stop()
    finally:
        d.kill()
    kinds = [e["event"] for e in latest_log().events]
    assert kinds.index("loop_stalled") < kinds.index("loop_resumed")


@pytest.mark.rt
def test_second_sigint_during_a_long_stall_exits_at_once(tmp_path):
    d = Daemon(write_cfg(tmp_path), Notify(tmp_path))
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        d.cli("sim", "stall", "--seconds", "10")
        time.sleep(0.3)
        d.proc.send_signal(signal.SIGINT)  # the stop waits for the stuck tick...
        time.sleep(0.3)
        t0 = time.monotonic()
        d.proc.send_signal(signal.SIGINT)  # ...the second does not
        rc = d.proc.wait(10)
        took = time.monotonic() - t0
    finally:
        d.kill()
    assert rc == 130 and took < 2.0, took  # was 9.7 s


# ---- item 11: a disk that refuses the log ----------------------------------------------


class FullDisk(logs.LogWriter):
    """A writer whose disk is full after the first few blocks."""

    room = 3

    def _block(self, kind: int, payload: bytes) -> None:
        if kind == logs.KIND_RECORDS:
            if self.room <= 0:
                raise OSError(errno.ENOSPC, "No space left on device")
            self.room -= 1
        super()._block(kind, payload)


def test_refused_blocks_are_counted_and_the_file_is_incomplete(tmp_path):
    from furuta_rt.core import records

    w = FullDisk(
        tmp_path / "run.frlog",
        {"format": "x", "columns": [], "record_size": 0, **logs.header(config.defaults())},
    )
    t = LogThread(w)
    for i in range(10):
        r = records(10)
        r["tick"] = np.arange(10) + 10 * i
        t.records(r)
    t.event("stop", ticks=100)
    assert t.close()
    assert t.failed_blocks == 7 and t.error and "No space" in t.error
    run = logs.read_run(tmp_path / "run.frlog")
    stop = [e for e in run.events if e["event"] == "stop"][0]
    assert stop["log_incomplete"] is True and stop["log_refused_blocks"] == 7
    assert not run.complete and len(run.records) == 30
    assert "incomplete" in logs.summary_line(tmp_path / "run.frlog")[1]


@pytest.fixture
def tiny_tmpfs(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("needs root to mount a 200 KB tmpfs")
    d = tmp_path / "tiny"
    d.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=200k,mode=0755", "tmpfs", str(d)],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    yield d
    subprocess.run(["umount", "-l", str(d)], capture_output=True)


@pytest.mark.root
@pytest.mark.rt
def test_full_disk_is_counted_warned_once_and_marked(tmp_path, tiny_tmpfs, monkeypatch):
    monkeypatch.setenv("LOGS_DIRECTORY", str(tiny_tmpfs))
    d = Daemon(write_cfg(tmp_path), Notify(tmp_path), extra_env={"LOGS_DIRECTORY": str(tiny_tmpfs)})
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        end = time.monotonic() + 15
        st = d.status()
        while st["log_refused_blocks"] == 0 and time.monotonic() < end:
            time.sleep(0.2)
            st = d.status()
        time.sleep(0.5)
        st = d.status()
        assert st["log_refused_blocks"] > 0 and st["log_dropped_blocks"] >= st["log_refused_blocks"]
        assert st["log_incomplete"] is True and "No space" in st["log_error"]
        assert "LOG INCOMPLETE" in d.cli("status").stdout
        assert d.stop() == 0
        err = d.proc.stderr.read()
    finally:
        d.kill()
    assert err.count("the disk refused the run log") == 1, err
    run = logs.read_run(logs.list_runs(tiny_tmpfs)[-1])
    assert not run.complete
    out = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "log", "ls", "--config", d.cfg],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "LOGS_DIRECTORY": str(tiny_tmpfs)},
    )
    assert "incomplete" in out.stdout and "complete" not in out.stdout.replace("incomplete", "")
    json.dumps(st)  # status stays plain JSON


# ---- measured fine today, and kept so ------------------------------------------------


@pytest.mark.rt
def test_a_10_mb_line_and_20000_pipelined_requests_leave_the_loop_alone(tmp_path):
    import socket

    d = Daemon(write_cfg(tmp_path), Notify(tmp_path))
    try:
        d.cli("arm")
        before = d.wait_state("ENGAGED")
        path = str(Path(os.environ["RUNTIME_DIRECTORY"]) / "control.sock")
        big = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        big.connect(path)
        big.settimeout(10)
        try:
            big.sendall(b"x" * (10 << 20) + b"\n")  # 10 MB in one line
        except OSError:
            pass  # dropped part-way: what it may do
        big.close()
        pipe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        pipe.connect(path)
        pipe.settimeout(30)
        got = [0]

        import threading

        def reader() -> None:
            buf = b""
            try:
                while got[0] < 20000:
                    chunk = pipe.recv(1 << 20)
                    if not chunk:
                        return
                    buf += chunk
                    *lines, buf = buf.split(b"\n")
                    got[0] += len(lines)
            except OSError:
                return

        t = threading.Thread(target=reader)
        t.start()
        try:
            pipe.sendall(b'{"cmd": "status"}\n' * 20000)
        except OSError:
            pass  # dropped: more than 256 KiB of requests unread (docs/operator.md)
        t.join(60)
        pipe.close()
        assert got[0] > 0  # answered as far as it let the daemon, then dropped
        after = d.status()
        assert after["state"] == "ENGAGED" and after["trip_cause"] == "none"
        assert after["ticks"] > before["ticks"] and after["ring_drops"] == 0
        assert d.stop() == 0
    finally:
        d.kill()


@pytest.mark.rt
def test_a_busy_second_core_costs_no_ring_drops_and_no_trip(tmp_path):
    import shutil as _sh

    d = Daemon(write_cfg(tmp_path), Notify(tmp_path))
    hog = None
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        if _sh.which("stress-ng"):
            hog = subprocess.Popen(["stress-ng", "--cpu", "1", "--timeout", "3s", "--quiet"])
        else:  # the same load without it: one process spinning on a core
            hog = subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    "import time\nend = time.time() + 3\nwhile time.time() < end: pass",
                ]
            )
        hog.wait(30)
        st = d.status()
        assert st["state"] == "ENGAGED" and st["trip_cause"] == "none"
        assert st["ring_drops"] == 0 and st["log_dropped_blocks"] == 0
        assert d.stop() == 0
    finally:
        if hog is not None and hog.poll() is None:
            hog.kill()
        d.kill()


def _engaged(before: set) -> bool:
    """A run log not in ``before`` has an engage event."""
    for p in set(logs.list_runs(os.environ["LOGS_DIRECTORY"])) - before:
        try:
            if any(e.get("event") == "engage" for e in logs.read_run(p).events):
                return True
        except logs.LogError:  # its header not written yet
            pass
    return False


@pytest.mark.rt
@pytest.mark.parametrize("name", ["SIGHUP", "SIGTSTP"])
def test_a_signal_during_run_stops_the_experiment_safely(tmp_path, name):
    """`furuta-rt run` in a terminal that closes (SIGHUP) or gets ^Z."""
    cfg = write_cfg(tmp_path, experiment={"duration_s": 20.0, "window_s": [1.0, 20.0]})
    before = set(logs.list_runs(os.environ["LOGS_DIRECTORY"]))
    proc = subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "run", "--config", str(cfg), "--quiet"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # the signal comes once the run has engaged (its log says so), not after
        # a fixed sleep: the start-up takes seconds on a loaded machine
        deadline = time.monotonic() + 60.0
        while not _engaged(before) and proc.poll() is None:
            assert time.monotonic() < deadline, "the run did not engage within 60 s"
            time.sleep(0.1)
        proc.send_signal(getattr(signal, name))
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and "Traceback" not in err, err
    run = latest_log()
    assert run.complete and run.records[-1]["tau"] == 0.0
    assert any(e["event"] == "engage" for e in run.events)
    assert [e for e in run.events if e["event"] == "stop_requested"][0]["reason"] == name
