"""The SCHED_FIFO loop thread on the sim backend, and what happens without
the privileges it needs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import CONFIGS, ROOT

from furuta_rt import config
from furuta_rt.core import lib
from furuta_rt.engine import experiment
from furuta_rt.runtime import realtime
from furuta_rt.runtime import run as rtrun

pytestmark = [pytest.mark.rt]


def rt_cfg(**over):
    raw = {
        "controller": {"kind": "fl"},
        "reference": {"omega_rad_s": 1.0},
        "experiment": {"duration_s": 2.0, "window_s": [0.5, 2.0]},
        # a shared VM can stall for tens of ms: this test is about records,
        # not about the overrun trip, which the stepped tests cover
        "safety": {"max_consecutive_overruns": 0},
        "loop": {"require_realtime": False, "ring_capacity": 8192},
    }
    for k, v in over.items():
        raw.setdefault(k, {}).update(v)
    return config.validate(raw)


def test_two_second_realtime_run_has_a_record_for_every_tick():
    warnings = []
    res = rtrun.realtime(rt_cfg(), warn=warnings.append)
    r = res.records
    lp = res.loop
    assert lp["ring_drops"] == 0
    assert len(r) == lp["ticks"]  # every tick that ran is in the log
    # tick indexes advance by one, or by 1 + the periods a late wake skipped
    steps = np.diff(r["tick"].astype(np.int64))
    skipped = np.diff(r["overruns"].astype(np.int64))
    assert (steps == 1 + skipped).all()
    assert r["tick"][-1] + 1 == lp["ticks"] + lp["overruns"]
    engaged = r[r["state"] == lib.FR_STATE_ENGAGED]
    assert engaged["t"][-1] >= 2.0 - 1e-9
    assert r["state"][-1] == lib.FR_STATE_IDLE and r["tau"][-1] == 0.0  # the stop tick
    assert res.state == experiment.COMPLETED and res.trip_cause == "none"
    assert res.log_path is not None  # the same path as `furuta-rt run`: a supervised run
    assert (r["compute_ns"] > 0).all()
    if lp["policy"] == "SCHED_FIFO":
        assert lp["priority"] == 80
    assert set(lp["wake_latency_us"]) == {"p50", "p99", "p999", "max"}
    assert set(lp["compute_us"]) == {"p50", "p99", "max"}
    assert np.isfinite(res.indexes["mav_e"])


def test_cli_run_realtime_summary_has_loop_object(tmp_path):
    out = tmp_path / "s.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "run",
            "--config",
            str(CONFIGS / "paper" / "pid-slow.yaml"),
            "--set",
            "experiment.duration_s=1.5",
            "--set",
            "experiment.window_s=[0.5, 1.5]",
            "--set",
            "safety.max_consecutive_overruns=0",
            "--summary-json",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    s = json.loads(out.read_text())
    loop = s["loop"]
    for k in (
        "policy",
        "priority",
        "ticks",
        "overruns",
        "ring_drops",
        "wake_latency_us",
        "compute_us",
    ):
        assert k in loop
    assert loop["ticks"] + loop["overruns"] >= 1500  # periods run or skipped


UNPRIV = textwrap.dedent("""
    import json, sys
    from furuta_rt import config
    from furuta_rt.runtime import run as rtrun
    cfg = config.validate({"experiment": {"duration_s": 0.3, "window_s": [0.1, 0.3]},
                           "safety": {"max_consecutive_overruns": 0},
                           "loop": {"require_realtime": %s, "ring_capacity": 1024,
                                    "hold_dma_latency": False}})
    warned = []
    try:
        res = rtrun.realtime(cfg, warn=warned.append)
    except PermissionError as e:
        print(json.dumps({"error": str(e)}))
        sys.exit(0)
    # and the run log records it in its start event
    from furuta_rt.engine import logs
    start = [e for e in logs.read_run(res.log_path).events if e["event"] == "start"][0]
    print(json.dumps({"policy": res.loop["policy"], "degraded": res.loop["degraded"],
                      "warned": warned, "ticks": res.loop["ticks"],
                      "overruns": res.loop["overruns"], "log_rt": start["rt"]}))
""")


def run_unprivileged(require: bool) -> dict:
    """Without CAP_SYS_NICE and CAP_IPC_LOCK, RLIMIT_RTPRIO 0 and a small
    RLIMIT_MEMLOCK: what an ordinary user gets."""
    if os.geteuid() != 0 or not shutil.which("setpriv"):
        pytest.skip("needs root and setpriv to drop privileges")
    code = UNPRIV % ("True" if require else "False")
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "HOME": "/tmp"}
    proc = subprocess.run(
        [
            "setpriv",
            "--bounding-set=-sys_nice,-ipc_lock",
            "--inh-caps=-sys_nice,-ipc_lock",
            "prlimit",
            "--rtprio=0",
            "--memlock=65536",
            "--",
            sys.executable,
            "-c",
            code,
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.root
def test_without_privileges_refuses_and_says_what_to_grant():
    out = run_unprivileged(require=True)
    msg = out["error"]
    assert "LimitRTPRIO" in msg or "LimitMEMLOCK" in msg
    assert "CAP_SYS_NICE" in msg or "CAP_IPC_LOCK" in msg
    assert "require_realtime: false" in msg
    assert "ulimit -r" in msg and "limits.conf" in msg  # a user outside systemd too


@pytest.mark.root
def test_without_privileges_runs_degraded_when_allowed():
    out = run_unprivileged(require=False)
    assert out["degraded"] is True and out["policy"] == "SCHED_OTHER"
    assert len(out["warned"]) == 1 and "LimitRTPRIO" in out["warned"][0]
    assert "ulimit -r" in out["warned"][0] and "limits.conf" in out["warned"][0]
    assert out["ticks"] + out["overruns"] >= 300  # periods run or skipped: 0.3 s
    assert out["log_rt"]["degraded"] is True and out["log_rt"]["policy"] == "SCHED_OTHER"
    assert "LimitRTPRIO" in out["log_rt"]["message"]


def test_warns_when_dma_latency_is_asked_for_but_not_held():
    class FakeLoop:
        def start_rt(self, **kw):
            return {"degraded": False, "dma_latency_held": False, "message": ""}

    warned = []
    realtime.start(FakeLoop(), config.defaults(), warned.append)
    assert len(warned) == 1 and "cpu_dma_latency" in warned[0] and "udev" in warned[0]
    cfg = config.replace(config.defaults(), {"loop.hold_dma_latency": False})
    warned.clear()
    realtime.start(FakeLoop(), cfg, warned.append)
    assert warned == []


def test_live_status_line_shows_the_state_a_few_times_a_second():
    """The one-line status of `furuta-rt run` on a terminal: t, q1, q2, tau,
    overruns and worst latency, rewritten in place, rate-limited."""
    import io
    import re
    import time as _time

    from furuta_rt.runtime.supervisor import Supervisor

    buf = io.StringIO()
    status = realtime.StatusLine(buf, interval_s=0.1)
    raw = {
        "loop": {"require_realtime": False, "ring_capacity": 16384},
        "safety": {"max_consecutive_overruns": 0, "heartbeat_timeout_s": 2.0},
        "arming": {"catch_hold_s": 0.05},
    }
    sup = Supervisor(config.validate(raw), auto_arm=True, status=status)
    sup.start()
    t0 = _time.monotonic()
    try:
        while _time.monotonic() - t0 < 0.8:
            sup.cycle()
            _time.sleep(0.01)
    finally:
        sup.stop()
    elapsed = _time.monotonic() - t0
    lines = [x for x in buf.getvalue().split("\r") if x.strip()]
    pat = re.compile(
        r"t +[\d.]+ s  q1 [+-][\d.]+  q2 [+-][\d.]+ rad  tau [+-][\d.]+ N·m  "
        r"overruns \d+  worst latency \d+ us"
    )
    assert len(lines) >= 3 and all(pat.search(x) for x in lines), lines[:3]
    assert len(lines) <= elapsed / 0.1 + 2  # rewritten in place, not once per cycle
    assert buf.getvalue().endswith("\n")  # closed on stop


two_cpus = pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="needs two CPUs this process may run on",
)


@two_cpus
def test_keep_off_cpu_moves_the_normal_threads_and_puts_them_back():
    import threading

    before = os.sched_getaffinity(0)
    cpu = min(before)
    seen = {}
    go, done = threading.Event(), threading.Event()

    def other():  # a thread that exists before the move (the log writer's case)
        go.wait(5)
        seen["during"] = os.sched_getaffinity(0)
        done.set()

    t = threading.Thread(target=other)
    t.start()
    restore = realtime.keep_off_cpu(cpu)
    try:
        assert os.sched_getaffinity(0) == before - {cpu}
        go.set()
        assert done.wait(5)
        assert seen["during"] == before - {cpu}
    finally:
        restore()
        t.join()
    assert os.sched_getaffinity(0) == before
    restore()  # twice: nothing more
    assert os.sched_getaffinity(0) == before
    nothing = realtime.keep_off_cpu(-1)  # an unpinned loop moves nothing
    assert os.sched_getaffinity(0) == before
    nothing()


@two_cpus
def test_a_pinned_loop_has_its_cpu_to_itself_while_it_runs():
    import threading

    before = os.sched_getaffinity(0)
    cpu = min(before)
    main = threading.get_native_id()
    seen = []
    stop = threading.Event()

    def watch():
        while not stop.wait(0.05):
            seen.append(os.sched_getaffinity(main))

    w = threading.Thread(target=watch)
    w.start()
    try:
        res = rtrun.realtime(rt_cfg(loop={"cpu": cpu}))
    finally:
        stop.set()
        w.join()
    assert res.state == experiment.COMPLETED
    assert before - {cpu} in seen  # the supervisor kept off the loop's CPU ...
    assert os.sched_getaffinity(0) == before  # ... and back after the run
