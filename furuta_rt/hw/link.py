"""The serial-link backend from Python: config -> ``fr_link_params``, the
emulated device (firmware/ports/host, started and stopped with the backend),
the probe and the run summary's ``link`` section.  The per-tick I/O is C
(csrc/backend_link.c); the protocol is docs/link-protocol.md."""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import math
import os
import shutil
import signal
import subprocess
import tempfile
import time
import weakref
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional

import numpy as np

from furuta_rt.config.types import Config
from furuta_rt.core import Backend, CoreError, ffi, lib
from furuta_rt.hw import plant, wiring

ROOT = Path(__file__).resolve().parent.parent.parent
FIRMWARE = ROOT / "firmware"
DEVICE_BIN = FIRMWARE / "build" / "furuta-dev"
STATE_NAMES = {0: "BOOT_SAFE", 1: "IDLE", 2: "ARMED", 3: "FAULT"}
#: the emulated device's watchdog at least, on its ticks time base (free-run)
LOCKSTEP_WATCHDOG_US = 500_000


class LinkError(OSError):
    """The link or the emulated device could not be set up (what to do); an
    OSError, as a device that cannot be opened is, so the commands report it."""


def fault_name(code: int) -> str:
    return ffi.string(lib.fr_link_fault_name(code)).decode()


def device_binary() -> Path:
    """The host port, built with `make -C firmware host` when missing or
    older than its sources (under a lock: tests build it at once)."""
    if not (FIRMWARE / "Makefile").exists():
        raise LinkError(
            "the emulated device needs the firmware/ sources (a git checkout of furuta-rt)"
        )
    if shutil.which("make") is None:
        raise LinkError("the emulated device is built with make: install make and a C compiler")
    (FIRMWARE / "build").mkdir(exist_ok=True)
    with open(FIRMWARE / "build" / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        r = subprocess.run(
            ["make", "-s", "-C", str(FIRMWARE), "host"], capture_output=True, text=True
        )
    if r.returncode != 0 or not DEVICE_BIN.exists():
        raise LinkError(f"`make -C firmware host` failed:\n{r.stderr.strip()}")
    return DEVICE_BIN


def device_args(cfg: Config) -> List[str]:
    """furuta-dev's options for the configured plant and emulated board."""
    em = cfg.backend.link.emulated
    pp = plant.plant_params(cfg)
    theta, beta = plant.plant_theta(cfg)  # the rig's own model (plant.model)
    args = [
        "--period", repr(cfg.loop.period_s),
        "--time-base", em.time_base,
        "--theta", ",".join(repr(float(t)) for t in theta),
        "--beta", repr(float(beta)),
        "--substeps", str(cfg.plant.substeps),
        "--plant-tau-max", repr(float(cfg.plant.tau_max_nm)),
        "--x0", ",".join(repr(float(x)) for x in pp.x0),
        "--counts-per-rev", str(em.counts_per_rev),
        "--zero", ",".join(repr(z) for z in link_params(cfg).zero_rad),
        "--output-max", repr(float(em.output_max_nm)),
        "--arm-limit", repr(float(em.arm_limit_rad)),
        "--gain-factor", repr(float(em.amp_gain_factor)),
    ]  # fmt: skip
    if em.encoder_counts_per_rev is not None:
        args += ["--encoder-counts", str(em.encoder_counts_per_rev)]
    for on, flag in (
        (em.motor_reversed, "--motor-reversed"),
        (em.arm_encoder_reversed, "--arm-encoder-reversed"),
        (em.pendulum_encoder_reversed, "--pendulum-encoder-reversed"),
    ):
        if on:
            args.append(flag)
    if em.rt_priority:
        args += ["--rt-priority", str(em.rt_priority)]
    if em.cpu >= 0:
        args += ["--cpu", str(em.cpu)]
    for spec in em.inject:
        args += ["--inject", str(spec)]
    return args


class EmulatedDevice:
    """furuta-dev behind a pseudo-terminal: ``link`` is the path the host
    opens; ``status()`` reads the device's own output (its --status file)."""

    def __init__(self, args: List[str], timeout_s: float = 5.0, own: bool = True) -> None:
        self.dir = tempfile.mkdtemp(prefix="furuta-link-")
        self.link = os.path.join(self.dir, "tty")
        self.status_path = os.path.join(self.dir, "status")
        self.stderr_path = os.path.join(self.dir, "device.log")
        self.hand_path = os.path.join(self.dir, "hand")
        self._hand_seq = 0
        cmd = [str(device_binary()), "--link", self.link, "--status", self.status_path]
        cmd += ["--hand", self.hand_path]
        if own:  # it dies with this process, however this process ends
            cmd += ["--parent", str(os.getpid())]
        cmd += args
        with open(self.stderr_path, "w") as err:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=err, stderr=err)
        end = time.monotonic() + timeout_s
        while not os.path.lexists(self.link):
            if self.proc.poll() is not None:
                raise LinkError(f"the emulated device exited at start: {self.log().strip()}")
            if time.monotonic() > end:
                self.stop()
                raise LinkError("the emulated device did not come up within 5 s")
            time.sleep(0.005)
        atexit.register(self.stop)

    def log(self) -> str:
        with open(self.stderr_path) as f:
            return f.read()

    def status(self) -> Dict[str, Any]:
        """The device's state as it publishes it (a consistent snapshot)."""
        dt = np.dtype(
            [("seq", "u4"), ("state", "u4"), ("latched", "u4"), ("enable", "u4"),
             ("output", "f4"), ("t_us", "u4"), ("last_cmd_us", "u4"), ("n_cmds", "u4"),
             ("n_watchdog", "u4"), ("n_arm_limit", "u4"), ("n_refused", "u4"),
             ("watchdog_us", "u4"), ("unplugged", "u4"), ("fault_us", "u4"),
             ("hand_seq", "u4"), ("pad", "u4"), ("x", "f8", 4), ("t0_ns", "u8"),
             ("proc_n", "u8"), ("proc_sum_ns", "u8"), ("proc_max_ns", "u8")]
        )  # fmt: skip
        for _ in range(1000):
            with open(self.status_path, "rb") as f:
                raw = f.read(dt.itemsize)
            if len(raw) < dt.itemsize:
                time.sleep(0.001)
                continue
            rec = np.frombuffer(raw, dtype=dt)[0]
            if rec["seq"] % 2 == 0:
                out: Dict[str, Any] = {
                    n: rec[n].item() if n != "x" else list(rec[n]) for n in dt.names or ()
                }
                out["state_name"] = STATE_NAMES.get(int(out["state"]), "?")
                return out
        raise LinkError("the emulated device's status stayed inconsistent")

    def turn(self, dq1_rad: float, dq2_rad: float, timeout_s: float = 5.0) -> None:
        """Turn the emulated joints by hand (as a user does for `hw
        calibrate`): the plant's q1, q2 move by these; back once applied."""
        self._hand_seq += 1
        tmp = self.hand_path + ".new"
        with open(tmp, "w") as f:
            f.write(f"{self._hand_seq} {dq1_rad!r} {dq2_rad!r}\n")
        os.replace(tmp, self.hand_path)
        self.signal(signal.SIGUSR1)
        end = time.monotonic() + timeout_s
        while self.status()["hand_seq"] != self._hand_seq:
            if not self.alive() or time.monotonic() > end:
                raise LinkError("the emulated device did not take the turn by hand")
            time.sleep(0.002)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            self.proc.send_signal(sig)

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 2 s; the directory goes."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(2.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self.dir, ignore_errors=True)


def link_params(cfg: Config, device: Optional[str] = None, lockstep: bool = False) -> Any:
    lk = cfg.backend.link
    p = ffi.new("fr_link_params *")
    p.device = (device or lk.device).encode()
    p.baud = lk.baud
    p.period_s = cfg.loop.period_s
    p.watchdog_us = int(round(lk.watchdog_s * 1e6))
    if lockstep:  # free-run is not paced by a clock: a stall of the host is no fault there
        p.watchdog_us = max(p.watchdog_us, LOCKSTEP_WATCHDOG_US)
    p.handshake_timeout_s = lk.handshake_timeout_s
    p.enc_sign = lk.encoder_signs
    p.zero_rad, p.wrap_q2, p.torque_sign = wiring.joint_frame(
        cfg, lk.pendulum_at_start, lk.torque_sign
    )
    p.max_missed = lk.max_missed
    p.max_crc_errors = lk.max_crc_errors
    p.max_seq_gaps = lk.max_seq_gaps
    p.max_stale = lk.max_stale
    p.lockstep = int(lockstep)
    # an answer lost in free-run is missed after this, well inside the
    # device's watchdog there (LOCKSTEP_WATCHDOG_US)
    p.lockstep_timeout_s = 0.2
    p.rx_priority = lk.rx_priority
    p.rx_cpu_mask = 0 if lk.rx_cpu < 0 else 1 << lk.rx_cpu
    p.expect_counts_per_rev = counts_per_rev(cfg) or [0, 0]
    return p


def counts_per_rev(cfg: Config) -> Optional[List[int]]:
    """The counts per revolution the config expects of the board (None: any)."""
    lk = cfg.backend.link
    if lk.counts_per_rev is not None:
        return [int(c) for c in lk.counts_per_rev]
    if lk.emulated.enabled:
        return [int(lk.emulated.counts_per_rev)] * 2
    return None


def percentile_us(hist: Any, n: int, q: float) -> Optional[float]:
    """The q-th percentile (%) of a 1 µs histogram of n entries, µs."""
    if n == 0:
        return None
    c = np.cumsum(np.frombuffer(ffi.buffer(hist), dtype=np.uint64))
    return float(np.searchsorted(c, math.ceil(q / 100.0 * n)))


def _cost(s: Any) -> Dict[str, Any]:
    """The host's time in the link per tick (read + write of one tick), µs."""
    n = int(s.cost_n)
    ticks = int(np.frombuffer(ffi.buffer(s.cost_hist), dtype=np.uint64).sum())  # one per write
    p99 = percentile_us(s.cost_hist, ticks, 99)  # 100 ns buckets
    return {
        "mean": s.cost_sum_ns / n / 1e3 if n else None,
        "p99": p99 / 10.0 if p99 is not None else None,
        "max": s.cost_tick_max_ns / 1e3 if n else None,
        "read_mean": s.cost_read_sum_ns / n / 1e3 if n else None,
        "read_max": s.cost_read_max_ns / 1e3 if n else None,
        "write_mean": s.cost_write_sum_ns / n / 1e3 if n else None,
        "write_max": s.cost_write_max_ns / 1e3 if n else None,
    }


def _split(s: Any) -> Dict[str, Any]:
    """The round trip's two crossings (where the device's clock is known)."""
    n = int(s.split_n)
    if not n:
        return {}
    out: Dict[str, Any] = {}
    for key, hist, total, mx in (
        ("up_us", s.up_hist, s.up_sum_ns, s.up_max_ns),
        ("down_us", s.down_hist, s.down_sum_ns, s.down_max_ns),
    ):
        out[key] = {
            "p50": percentile_us(hist, n, 50),
            "p99": percentile_us(hist, n, 99),
            "max": mx / 1e3,
            "mean": total / n / 1e3,
        }
    out["missed_by"] = {"up": int(s.missed_up), "down": int(s.missed_down)}
    return {"crossings": out}


class LinkBackend(Backend):
    """The board over its serial line, handshaken; owns the emulated device
    when it started one (stopped by :meth:`close`)."""

    def __init__(self, p: Any, device: Optional[EmulatedDevice] = None) -> None:
        out = ffi.new("fr_backend **")
        err = ffi.new("char[512]")
        rc = lib.fr_link_open(p, out, err, 512)
        if rc < 0:
            if device is not None:
                device.stop()
            msg = ffi.string(err).decode() or "bad link parameters"
            raise CoreError("open the serial link", rc, msg)
        self._ptr = ffi.gc(out[0], lib.fr_backend_close)
        self.params = p
        self.device = device
        self.virtual = bool(p.lockstep)
        self._final: Dict[str, Any] = {}  # the report and trip detail at close
        if device is not None:  # the device goes with the backend, however it goes
            weakref.finalize(self, device.stop)

    def close(self) -> None:
        """Zero output, close the line, stop the emulated device."""
        if self._ptr is not None:
            with contextlib.suppress(CoreError):
                self.safe_off()
            self._final = {"report": self.report(), "trip_detail": self.trip_detail()}
            ptr = self._ptr
            ffi.gc(ptr, None)  # closed here, not again by the collector
            lib.fr_backend_close(ptr)
            self._ptr = None
        if self.device is not None:
            self.device.stop()
            self.device = None

    def ident(self) -> Dict[str, Any]:
        i = ffi.new("fr_link_ident *")
        lib.fr_link_get_ident(self._ptr, i)
        return {
            "board": ffi.string(i.board).decode(errors="replace"),
            "serial": int(i.serial),
            "protocol": int(i.version),
            "firmware": f"{i.fw_major}.{i.fw_minor}.{i.fw_patch}",
            "counts_per_rev": [int(i.counts_per_rev[0]), int(i.counts_per_rev[1])],
            "output_lsb_nm": float(i.output_lsb),
            "output_max_nm": float(i.output_max),
            "arm_limit_rad": float(i.arm_limit_rad),
            "watchdog_s": i.watchdog_us * 1e-6,
        }

    def stats(self) -> Dict[str, Any]:
        s = ffi.new("fr_link_stats *")
        lib.fr_link_get_stats(self._ptr, s)
        n = int(s.rtt_n)
        return {
            "sent": int(s.sent),
            "received": int(s.received),
            "missed": int(s.missed),
            "late": int(s.late),
            "crc_errors": int(s.crc_errors),
            "junk_bytes": int(s.junk_bytes),
            "seq_gaps": int(s.seq_gaps),
            "stale_clock": int(s.stale_clock),
            "fault": fault_name(int(s.fault)),
            "device_state": STATE_NAMES.get(int(s.device_state), "?"),
            "device_faults": int(s.device_faults),
            "round_trip_us": {
                "n": n,
                "min": s.rtt_min_ns / 1e3 if n else None,
                "p50": percentile_us(s.rtt_hist, n, 50),
                "p99": percentile_us(s.rtt_hist, n, 99),
                "max": s.rtt_max_ns / 1e3 if n else None,
                "mean": s.rtt_sum_ns / n / 1e3 if n else None,
            },
            "host_cost_us": _cost(s),
            **_split(s),
        }

    def report(self) -> Dict[str, Any]:
        """The run summary's ``link``: round trips, missed frames, faults, the
        device's identity (as they were at close, once closed)."""
        if self._ptr is None:
            return dict(self._final.get("report", {}))
        out = {**self.stats(), "ident": self.ident()}
        if self.device is not None and self.device.alive():
            st = self.device.status()  # the emulated device's own share of the round trip
            n = int(st["proc_n"])
            out["device_us"] = {
                "n": n,
                "mean": st["proc_sum_ns"] / n / 1e3 if n else None,
                "max": st["proc_max_ns"] / 1e3 if n else None,
            }
        return {"link": out}

    def trip_detail(self) -> str:
        """The link fault behind a "backend" trip, e.g. "link_crc" ('' if none)."""
        if self._ptr is None:
            return str(self._final.get("trip_detail", ""))
        s = ffi.new("fr_link_stats *")
        lib.fr_link_get_stats(self._ptr, s)
        return f"link_{fault_name(int(s.fault))}" if s.fault else ""

    def counts(self) -> List[int]:
        c = ffi.new("int32_t[2]")
        lib.fr_link_counts(self._ptr, c)
        return [int(c[0]), int(c[1])]


def open_backend(cfg: Config) -> LinkBackend:
    """The configured link; with backend.link.emulated.enabled, the emulated
    device is started first (and stopped when the backend closes)."""
    lk = cfg.backend.link
    em = lk.emulated
    if not em.enabled:
        return LinkBackend(link_params(cfg))
    dev = EmulatedDevice(device_args(cfg))
    try:
        p = link_params(cfg, device=dev.link, lockstep=em.time_base == "ticks")
        if em.time_base == "wall":  # its clock is ours: the round trip splits
            p.clock_origin_ns = int(dev.status()["t0_ns"])
        return LinkBackend(p, dev)
    except Exception:
        dev.stop()
        raise


def probe(cfg: Config, seconds: float, emit: Callable[[str], None]) -> Dict[str, Any]:
    """Handshake, print the device's identity, read the encoders for a while
    (zero output, enable off throughout)."""
    be = open_backend(cfg)
    try:
        i = be.ident()
        emit(
            f"device: {i['board']} serial {i['serial']:08x} firmware {i['firmware']} "
            f"protocol {i['protocol']} (host protocol {lib_protocol()})"
        )
        emit(
            f"  counts/rev {i['counts_per_rev'][0]} / {i['counts_per_rev'][1]}, output "
            f"{i['output_lsb_nm']:g} N·m per LSB, clamp ±{i['output_max_nm']:g} N·m, arm limit "
            f"{i['arm_limit_rad']:g} rad, watchdog {i['watchdog_s'] * 1e3:g} ms"
        )
        be.safe_off()
        end = time.monotonic() + seconds
        n = 0
        q: List[float] = [0.0, 0.0]
        while True:
            q, _ = be.read()
            c = be.counts()
            emit(
                f"  arm {c[0]:+8d} counts {math.degrees(q[0]):+9.2f} deg   pendulum "
                f"{c[1]:+8d} counts {math.degrees(q[1]):+9.2f} deg"
            )
            n += 1
            if time.monotonic() >= end:
                break
            be.write(0.0)  # zero, enable off: a command the next read answers
            time.sleep(0.25)
        st = be.stats()
        emit(
            f"zero output, enable off; round trip p50 {st['round_trip_us']['p50']} µs, "
            f"missed {st['missed']}"
        )
        return {"readings": n, "q": q, "ident": i}
    finally:
        be.close()


def lib_protocol() -> int:
    return int(lib.FR_LINK_PROTOCOL)
