#!/usr/bin/env python3
"""The serial link at 1 kHz beside cyclictest and the sim backend, measured
in one run on the same machine.

1. Round trip over the pseudo-terminal (command sent -> sample received, the
   receive thread's timestamp) p50/p99/max and missed frames over --seconds
   of `furuta-rt run` on configs/rig/link-emulated.yaml (the emulated
   device on its wall-clock time base, SCHED_FIFO), beside the same run on
   the sim backend and cyclictest (wake-up latency at the same priority);
   the host link cost per tick (time inside the link's read and write: mean,
   p99, max; read and write apart).  The round trip is split at the device
   (the emulated device's clock is this host's): up = command sent -> the
   device took it, down = -> its answer received, and each missed answer
   that came later is put down to the crossing that lost the time.
   Beside it, the floor of the kernel path: tools/pty_echo.c, a bare C echo
   over a pseudo-terminal with the same threads, priorities and CPUs as the
   link run (and once more not pinned, pty_echo_any) and no furuta-rt at
   all, split and missed counted the same way; its write_us (the tick's
   write() into the pty) is the reference of the link's host cost.
2. The paper's fl-fast through the emulated device vs the sim backend at
   the same resolution (4096 counts/rev): MAV{e} in free-run (the device's
   ticks time base, no delay either side) and in real time.
3. A killed host: --kills times, `furuta-rt run` on the emulated device is
   SIGKILLed while the device drives; the device's own clock says how long
   after the last command its watchdog cut the drive.

    sudo apt-get install rt-tests     # cyclictest
    .venv/bin/python tools/bench_link.py --seconds 60 --kills 20

Targets (issue 22): round trip p99 <= 250 us and 0 missed over 60 s on a
quiet machine; host link cost <= 10 us per tick (held to the mean; p99 and
max printed); fl-fast within 2 % of the sim's MAV{e}; zero drive within the
watchdog in every kill.  configs/rig/link-emulated.yaml pins the loop, the
receive thread and the device to CPU 0 (this process's other threads are
kept off loop.cpu); --set overrides it, e.g. --set loop.cpu=-1
--set backend.link.rx_cpu=-1 --set backend.link.emulated.cpu=-1 (docs/
link-protocol.md, "Timing").  --only-link: the link run and the echoes only
(a quick comparison, e.g. --seconds 15 --only-link).  --isolate 0: the
host tuning docs/link-protocol.md recommends, `furuta-rt hw isolate --cpu
0` (the kernel's unbound workqueues on the loop's CPU, the movable kernel
threads off it), for the whole bench (root, undone after; the figures say
what moved).  --workqueue-cpus 0: the workqueue mask alone.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import bench_rt

from furuta_rt import config
from furuta_rt.engine import experiment
from furuta_rt.hw import link
from furuta_rt.runtime import run as rtrun

EMU = ROOT / "configs" / "rig" / "link-emulated.yaml"


def run_link(seconds: float, priority: int, sets: List[str]) -> Dict[str, Any]:
    cfg = config.load_config(
        EMU,
        [
            f"experiment.duration_s={seconds}",
            f"experiment.window_s=[{max(seconds - 5.03, 0.0)}, {seconds}]",
            f"loop.priority={priority}",
            f"backend.link.rx_priority={priority + 1}",
            f"backend.link.emulated.rt_priority={priority - 1}",
            *sets,
        ],
    )
    res = rtrun.realtime(cfg)
    lkc = cfg.backend.link
    place = [cfg.loop.cpu, lkc.rx_cpu, lkc.emulated.cpu]  # loop, receive thread, device
    io = res.loop.get("timing", {}).get("io_round_trip_us", {})
    lk = res.backend["link"]
    return {
        "round_trip_us": lk["round_trip_us"],
        "missed": lk["missed"],
        "sent": lk["sent"],
        "host_cost_us": lk["host_cost_us"],
        "crossings": lk.get("crossings"),
        "device_us": lk.get("device_us"),
        "wake_latency_us": res.loop["wake_latency_us"],
        # the loop's own I/O histogram (log buckets: upper bounds) holds the same
        "loop_io_round_trip_us": {k: io.get(k) for k in ("p50", "p99", "max")},
        "overrides": sets,
        "placement_cpus": place,
        "mav_e": res.indexes["mav_e"],
        "state": res.state,
        "trip": res.trip_cause,
    }


def pty_echo(seconds: float, priority: int, cpus: Optional[List[int]] = None) -> Dict[str, Any]:
    """tools/pty_echo.c built and run: the pseudo-terminal's own round trip,
    its three threads pinned to `cpus` (tick, receive, device; -1 = any)."""
    cc = shutil.which("cc")
    if cc is None:
        return {"error": "no C compiler (cc)"}
    with tempfile.TemporaryDirectory() as d:
        exe = Path(d) / "pty_echo"
        subprocess.run([cc, "-O2", "-o", str(exe), str(ROOT / "tools" / "pty_echo.c"),
                        "-lpthread"], check=True)  # fmt: skip
        args = [str(exe), repr(seconds), str(priority)] + [str(c) for c in cpus or []]
        out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return dict(json.loads(out))


def targets(link_fig: Dict[str, Any], echoes: List[Dict[str, Any]]) -> Dict[str, Any]:
    """Issue 22's timing targets beside the bare echo's figures of the same run."""
    rt_p99 = link_fig["round_trip_us"]["p99"]
    cost = link_fig["host_cost_us"]["mean"]
    ok = [e for e in echoes if "missed" in e]
    floor = min((e["missed"] for e in ok), default=None)
    out: Dict[str, Any] = {
        "round_trip_p99_us": {"value": rt_p99, "target_le": 250, "met": rt_p99 <= 250,
                              "echo": [e["round_trip_us"]["p99"] for e in ok]},
        "missed": {"value": link_fig["missed"], "target": 0, "met": link_fig["missed"] == 0,
                   "echo": [e["missed"] for e in ok]},
        "host_cost_mean_us": {"value": round(cost, 2), "target_le": 10, "met": cost <= 10,
                              "echo_write_mean": [e.get("write_us", {}).get("mean") for e in ok]},
    }  # fmt: skip
    if floor:
        out["missed"]["note"] = (
            f"the bare pty echo itself missed {floor} answers in this run: zero missed is "
            "not reachable through this machine's pseudo-terminal (its kernel worker is "
            "SCHED_OTHER; docs/link-protocol.md, Timing)"
        )
    return out


def mav_free_run() -> Dict[str, float]:
    out = {}
    for kind in ("link", "sim"):
        cfg = config.load_config(EMU, ["backend.link.emulated.time_base=ticks"])
        if kind == "sim":
            sim = {"backend.kind": "sim", "plant.counts_per_rev": 4096, "plant.tau_max_nm": 2.0}
            cfg = config.replace(cfg, sim)
        out[kind] = experiment.free_run(cfg).indexes["mav_e"]
    return out


def mav_realtime_sim(seconds: float, priority: int) -> float:
    cfg = config.load_config(
        EMU,
        [
            "backend.kind=sim",
            "plant.counts_per_rev=4096",
            f"experiment.duration_s={seconds}",
            f"experiment.window_s=[{max(seconds - 5.03, 0.0)}, {seconds}]",
            f"loop.priority={priority}",
        ],
    )
    return float(rtrun.realtime(cfg).indexes["mav_e"])


def kill_tries(n: int) -> List[Dict[str, Any]]:
    out = []
    for _ in range(n):
        # the config's plant: upright at rest, the counters zero there
        dev = link.EmulatedDevice(["--rt-priority", "79", "--x0", "0,0,0,0", "--zero", "0,0"])
        host = subprocess.Popen(
            [sys.executable, "-m", "furuta_rt", "run", "--config", str(EMU), "--quiet",
             "--duration", "30", "--set", "backend.link.emulated.enabled=false",
             "--set", f"backend.link.device={dev.link}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        try:
            end = time.monotonic() + 30
            while dev.status()["state_name"] != "ARMED" and time.monotonic() < end:
                time.sleep(0.002)
            time.sleep(0.2)  # driving for a while
            armed = dev.status()["state_name"] == "ARMED"  # else it faulted before the kill
            host.send_signal(signal.SIGKILL)
            end = time.monotonic() + 5
            while dev.status()["state_name"] != "FAULT" and time.monotonic() < end:
                time.sleep(0.001)
            st = dev.status()
            out.append(
                {
                    "armed_at_kill": armed,
                    "zero": st["enable"] == 0 and st["output"] == 0.0,
                    "after_last_command_us": st["fault_us"] - st["last_cmd_us"],
                    "watchdog_us": st["watchdog_us"],
                }
            )
        finally:
            host.kill()
            host.wait()
            dev.stop()
    return out


@contextlib.contextmanager
def unbound_workqueues_on(cpus: Optional[str]) -> Iterator[Optional[str]]:
    """The kernel's unbound workqueues (among them the tty layer's flush of
    a write to the device's side, which wakes the device) on `cpus` ("0",
    "0,2") for the block, the old mask put back after it; None: as they are.

    Why (docs/link-protocol.md, "Timing"): the worker of a tick's write is a
    SCHED_OTHER kworker; on the loop's CPU, where only SCHED_FIFO threads of
    ours run (the rest are kept off it), it runs as soon as the tick sleeps;
    elsewhere it can wait behind any normal thread.  Root only; a system
    setting, so the bench says it made it and undoes it."""
    if cpus is None:
        yield None
        return
    from furuta_rt.runtime import isolate as iso

    wq = Path("/") / iso.WQ_MASK
    old = wq.read_text().strip()
    wq.write_text(iso.cpumask({int(c) for c in cpus.split(",")}) + "\n")
    try:
        yield wq.read_text().strip()
    finally:
        wq.write_text(old + "\n")


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--json", type=Path, help="write the figures here too")
    ap.add_argument("--only-link", action="store_true",
                    help="only the link run and the bare echo beside it (a quick comparison)")  # fmt: skip
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override of the link run, e.g. backend.link.rx_cpu=0")  # fmt: skip
    ap.add_argument("--workqueue-cpus", metavar="LIST", default=None,
                    help="put the kernel's unbound workqueues on these CPUs for the whole "
                         "bench (root; e.g. 0, the loop's CPU), put back after it")  # fmt: skip
    ap.add_argument("--isolate", metavar="CPU", type=int, default=None,
                    help="`furuta-rt hw isolate --cpu CPU` for the whole bench (root: the "
                         "workqueues on CPU, the movable kernel threads off it), undone after")  # fmt: skip
    a = ap.parse_args(argv)
    if a.isolate is not None and a.workqueue_cpus is not None:
        ap.error("--isolate sets the workqueue mask itself: give one of the two")
    with unbound_workqueues_on(a.workqueue_cpus) as wq, isolated(a.isolate) as iso_fig:
        return bench(a, wq or (iso_fig or {}).get("workqueue_mask"), iso_fig)


@contextlib.contextmanager
def isolated(cpu: Optional[int]) -> Iterator[Optional[Dict[str, Any]]]:
    """furuta_rt.runtime.isolate for the block (None: nothing changed)."""
    if cpu is None:
        yield None
        return
    from furuta_rt.cli.isolatecmd import STATE
    from furuta_rt.runtime import isolate as iso

    if Path(STATE).exists():  # isolated already: its "before" is not ours to save
        sys.exit(f"{STATE} exists: the host is isolated already (furuta-rt hw isolate "
                 "--undo first, or bench without --isolate)")  # fmt: skip
    saved = iso.isolate(cpu)
    try:
        yield {**iso.summary(saved), "workqueue_mask": iso.cpumask({cpu})}
    finally:
        iso.restore(saved)


def bench(
    a: argparse.Namespace, wq: Optional[str], iso_fig: Optional[Dict[str, Any]] = None
) -> int:
    exe = shutil.which("cyclictest")
    fig: Dict[str, Any] = {"seconds": a.seconds, "unbound_workqueue_cpumask": wq or "as found"}
    if iso_fig is not None:
        fig["isolate"] = iso_fig
    print(f"link: furuta-rt run through the emulated device, {a.seconds:g} s ...", flush=True)
    fig["link"] = run_link(a.seconds, a.priority, a.set)
    place = fig["link"]["placement_cpus"]
    print(f"pty_echo: the bare pseudo-terminal round trip, {a.seconds:g} s, "
          f"pinned as the link run (CPUs {place}) ...", flush=True)  # fmt: skip
    fig["pty_echo"] = pty_echo(a.seconds, a.priority, place)
    if any(c >= 0 for c in place):
        print(f"pty_echo_any: the same, not pinned, {a.seconds:g} s ...", flush=True)
        fig["pty_echo_any"] = pty_echo(a.seconds, a.priority)
    fig["targets"] = targets(fig["link"], [fig["pty_echo"], fig.get("pty_echo_any", {})])
    if a.only_link:
        print(json.dumps(fig, indent=2))
        if a.json:
            a.json.write_text(json.dumps(fig, indent=2))
        return 0
    print(f"sim: furuta-rt run on the sim backend, {a.seconds:g} s ...", flush=True)
    ours = bench_rt.run_ours(EMU.parent.parent / "paper" / "fl-fast.yaml", a.seconds,
                             a.priority, 1000, -1)  # fmt: skip
    fig["sim"] = {"wake_latency_us": ours["lat"], "compute_us": ours["compute"]}
    if exe:
        print(f"cyclictest {a.seconds:g} s ...", flush=True)
        fig["cyclictest"] = bench_rt.run_cyclictest(exe, a.seconds, a.priority, 1000, -1)["lat"]
    else:
        fig["cyclictest"] = "not installed (apt-get install rt-tests)"
    print("fl-fast MAV{e}: free-run through the device and on sim; real time on sim ...")
    fig["mav_free_run"] = mav_free_run()
    fig["mav_realtime"] = {
        "link": fig["link"]["mav_e"],
        "sim": mav_realtime_sim(a.seconds, a.priority),
    }
    print(f"{a.kills} killed hosts ...", flush=True)
    kills = kill_tries(a.kills)
    fig["kills"] = {
        "tries": len(kills),
        "armed_at_kill": sum(k["armed_at_kill"] for k in kills),
        "zero_drive": sum(k["zero"] for k in kills),
        "after_last_command_us": sorted(
            k["after_last_command_us"] for k in kills if k["armed_at_kill"]
        ),
        "watchdog_us": kills[0]["watchdog_us"] if kills else None,
    }
    print(json.dumps(fig, indent=2))
    if a.json:
        a.json.write_text(json.dumps(fig, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
