"""The Sensoray 626 backend from Python: config -> ``fr_s626_params``, the
rig values that must be measured, the simulated board for dry runs, and the
probe.  The per-tick I/O is C (csrc/backend_s626.c)."""

from __future__ import annotations

import math
import time
from typing import Any, Dict, List, Optional, Tuple

from furuta_rt.config import replace
from furuta_rt.config.findings import Finding
from furuta_rt.config.types import Config
from furuta_rt.core import Backend, CoreError, ffi, lib
from furuta_rt.hw import plant, simboard, wiring

#: rig values with no default: each could move a real motor if guessed
REQUIRED = {
    "counts_per_rev": "count an encoder turn by hand, or read the encoder's data sheet and "
    "the driver's decoding (stock s626: 1x)",
    "pendulum_at_start": "where the pendulum rests when the daemon starts (normally 'hanging')",
    "amp_gain_a_per_v": "the servo amplifier's current-mode gain, from its DIP switches / manual",
    "motor_kt_nm_per_a": "the motor's torque constant, from its data sheet",
    "tau_max_nm": "the amplifier's current limit times Kt, or less",
    "encoder_signs": "+1 or -1 per joint: run `furuta-rt hw probe` and turn each joint by hand; "
    "q1 must grow counter-clockwise, q2 clockwise (Fig. 1)",
}

#: stand-ins for the rig values where nothing is driven: safe-off writes
#: DAC code 8191 and hw probe only reads, and no value here changes that
#: code; the torque limit is tiny all the same.
STAND_INS: Dict[str, Any] = {
    "counts_per_rev": [1000.0, 1000.0],
    "pendulum_at_start": "upright",
    "amp_gain_a_per_v": 1.0,
    "motor_kt_nm_per_a": 1.0,
    "tau_max_nm": 1e-3,
    "encoder_signs": [1, 1],
}


def missing_rig_values(cfg: Config) -> List[str]:
    """The REQUIRED rig values the config does not set yet."""
    s = cfg.backend.s626.to_dict()  # the keys by name
    return [k for k in REQUIRED if s[k] is None]


def with_stand_ins(cfg: Config) -> Tuple[Config, List[str]]:
    """cfg with the rig values not set yet replaced by STAND_INS (for
    safe-off and hw probe, which must work before the rig is calibrated),
    and the names of those values."""
    missing = missing_rig_values(cfg)
    if not missing:
        return cfg, []
    stand_ins = {f"backend.s626.{k}": STAND_INS[k] for k in missing}
    return replace(cfg, stand_ins, "the stand-ins of an uncalibrated rig"), missing


def findings(cfg: Config) -> List[Any]:

    s = cfg.backend.s626
    out: List[Finding] = []
    named = s.to_dict()  # the required keys by name
    for key, how in REQUIRED.items():
        if named[key] is None:
            out.append(
                Finding(
                    "error",
                    f"backend.s626.{key}",
                    None,
                    f"a value measured on the rig (required by backend.kind: s626): {how}",
                )
            )
    for sign in s.encoder_signs or []:
        if sign not in (1, -1):
            out.append(
                Finding(
                    "error",
                    "backend.s626.encoder_signs",
                    s.encoder_signs,
                    "+1 or -1 for each joint",
                )
            )
            break
    if s.torque_sign is None:
        out.append(
            Finding(
                "warning",
                "backend.s626.torque_sign",
                None,
                "+1 or -1 as measured by `furuta-rt hw calibrate` (+1 assumed: a "
                "motor wired backwards would drive the arm the wrong way)",
            )
        )
    elif s.torque_sign not in (1, -1):
        out.append(
            Finding(
                "error",
                "backend.s626.torque_sign",
                s.torque_sign,
                "+1 or -1 (-1: the motor is wired backwards)",
            )
        )
    if s.encoder_channels[0] == s.encoder_channels[1]:
        out.append(
            Finding(
                "error",
                "backend.s626.encoder_channels",
                s.encoder_channels,
                "two different counter channels",
            )
        )
    start = cfg.backend.simulated.start
    if s.library == "simulated" and s.pendulum_at_start not in (None, start):
        # the backend's zero (q2 = pi where it hangs) must be where the simulated
        # pendulum is: else it reads q2 = pi upright and trips q2_limit far out
        out.append(
            Finding(
                "error",
                "backend.s626.pendulum_at_start",
                s.pendulum_at_start,
                f"backend.simulated.start ({start}) on the simulated board: the "
                "simulated pendulum starts there, so the encoder's zero must "
                f"assume it; set backend.simulated.start: {s.pendulum_at_start} "
                "(what `hw calibrate` writes in its snippet) or pendulum_at_start: "
                f"{start}",
            )
        )
    if s.library != "simulated" and not s.charge_pump.enabled:
        out.append(
            Finding(
                "warning",
                "backend.s626.charge_pump.enabled",
                False,
                "true on real hardware, with the amplifier's enable wired to a "
                "charge pump on that DIO channel: otherwise nothing stops the motor "
                "when the process stalls or dies (docs/safety.md)",
            )
        )
    if s.library != "simulated" and not cfg.loop.require_realtime:
        out.append(
            Finding(
                "warning",
                "loop.require_realtime",
                False,
                "true on real hardware: a loop without SCHED_FIFO can miss periods",
            )
        )
    if s.tau_max_nm is not None and cfg.safety.tau_max_nm > s.tau_max_nm:
        out.append(
            Finding(
                "warning",
                "safety.tau_max_nm",
                cfg.safety.tau_max_nm,
                f"<= backend.s626.tau_max_nm = {s.tau_max_nm:g} (the clamp should "
                "bind before the amplifier saturates)",
            )
        )
    return out


def library_path(cfg: Config) -> str:
    lib_name = cfg.backend.s626.library
    if lib_name == "simulated":
        return str(simboard.library_path())
    return lib_name


def s626_params(cfg: Config) -> Any:
    s = cfg.backend.s626
    missing = missing_rig_values(cfg)
    if missing:
        raise ValueError(
            "backend.s626 is missing rig values: "
            + ", ".join(missing)
            + "; run `furuta-rt check --config FILE`"
        )
    p = ffi.new("fr_s626_params *")
    p.device = s.device.encode()
    p.library = library_path(cfg).encode()
    p.ao_subdev, p.ao_channel = s.ao_subdevice, s.ao_channel
    p.counter_subdev = s.counter_subdevice
    p.enc_channel = s.encoder_channels
    p.enc_sign = s.encoder_signs
    p.counts_per_rev = s.counts_per_rev
    p.zero_rad, p.wrap_q2, p.torque_sign = wiring.joint_frame(
        cfg, s.pendulum_at_start, s.torque_sign
    )
    p.amp_gain_a_per_v = s.amp_gain_a_per_v
    p.kt_nm_per_a = s.motor_kt_nm_per_a
    p.tau_max_nm = s.tau_max_nm
    p.preload = s.preload
    p.combined_io = int(s.io == "combined")
    p.virtual_time = int(s.library == "simulated" and cfg.backend.simulated.time_base == "ticks")
    cp = s.charge_pump
    p.charge_pump = int(cp.enabled)
    p.cp_subdev, p.cp_channel = cp.subdevice, cp.channel
    return p


class S626Backend(Backend):
    """The board, opened, locked, zeroed and with its counters preloaded."""

    def __init__(self, p: Any) -> None:
        out = ffi.new("fr_backend **")
        err = ffi.new("char[512]")
        rc = lib.fr_s626_open(p, out, err, 512)
        if rc < 0:
            raise CoreError("open the Sensoray 626", rc, ffi.string(err).decode())
        self._ptr = ffi.gc(out[0], lib.fr_backend_close)
        self.params = p

    def describe(self) -> str:
        buf = ffi.new("char[4096]")
        lib.fr_s626_describe(self._ptr, buf, 4096)
        return ffi.string(buf).decode()

    def counts(self) -> tuple:
        c, r = ffi.new("int64_t[2]"), ffi.new("uint32_t[2]")
        lib.fr_s626_counts(self._ptr, c, r)
        return list(c), list(r)

    def read_positions(self) -> List[float]:
        """Read both encoders now, outside the loop (no DAC write)."""
        q = ffi.new("double[2]")
        rc = lib.fr_s626_poll(self._ptr, q)
        if rc < 0:
            raise CoreError("read the encoders", rc, "the board did not answer the read list")
        return [q[0], q[1]]


def prepare_simulated(cfg: Config, reset: Optional[bool] = None, stand_ins: bool = False) -> None:
    """Create the simulated board's state (from the config's model and plant)
    when it is missing, or always when ``reset``.  A board made from stand-in
    rig values (``stand_ins``: safe-off or the probe before calibration) is
    marked so, and re-created by the next calibrated open."""

    s = cfg.backend.s626
    sim = cfg.backend.simulated
    path = simboard.state_path_for(s.device)
    import os

    marker = path + ".stand-ins"
    if os.path.lexists(marker) and not stand_ins:
        reset = True  # never drive a board whose gains were stand-ins
    if not (reset if reset is not None else sim.reset) and os.path.exists(path):
        return
    if os.path.lexists(marker):
        os.unlink(marker)  # never written through: it may be a planted symlink
    if stand_ins:
        fd = os.open(
            marker, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o640
        )
        with os.fdopen(fd, "w") as f:
            f.write("made from stand-in rig values by safe-off or hw probe\n")
    pp = plant.plant_params(cfg)
    theta, beta = plant.plant_theta(cfg)  # the rig's own model (plant.model)
    # the board's own wiring (backend.simulated.*), whatever backend.s626 believes:
    # its encoders count with q (Fig. 1) unless reversed, a reversed motor or an
    # amplifier gain off by a factor scale the DAC's torque
    flip = {True: -1, False: 1}
    # set, or stand-ins (with_stand_ins)
    assert s.amp_gain_a_per_v is not None and s.motor_kt_nm_per_a is not None
    assert s.counts_per_rev is not None
    gain = s.amp_gain_a_per_v * sim.amp_gain_factor * flip[sim.motor_reversed]
    cpr = sim.counts_per_rev or int(round(s.counts_per_rev[1]))
    simboard.SimBoard.create(
        path,
        amp_gain_a_per_v=gain,
        kt_nm_per_a=s.motor_kt_nm_per_a,
        theta=theta,
        beta=beta,
        substeps=cfg.plant.substeps,
        counts_per_rev=cpr,
        tau_max_nm=cfg.plant.tau_max_nm,
        x0=list(pp.x0),
        start=sim.start,
        ao_channel=s.ao_channel,
        arm_counter=s.encoder_channels[0],
        pend_counter=s.encoder_channels[1],
        arm_sign=flip[sim.arm_encoder_reversed],
        pend_sign=flip[sim.pendulum_encoder_reversed],
        tick_s=cfg.loop.period_s if sim.time_base == "ticks" else None,
        enable=(
            (s.charge_pump.subdevice, s.charge_pump.channel) if s.charge_pump.enabled else None
        ),
        enable_drop_s=sim.amp_enable_drop_s,
    )


def open_backend(
    cfg: Config, reset_simulated: bool = False, calibrated: bool = True
) -> S626Backend:
    """Open the board; with the simulated board, create it if missing (and
    re-create it when ``reset_simulated``).  ``calibrated=False``: rig values
    not set yet get stand-ins (only for writing zero and reading)."""
    missing: List[str] = []
    if not calibrated:
        cfg, missing = with_stand_ins(cfg)
    if cfg.backend.s626.library == "simulated":
        prepare_simulated(cfg, reset=True if reset_simulated else False, stand_ins=bool(missing))
    return S626Backend(s626_params(cfg))


def probe(cfg: Config, seconds: float, emit: Any, interval_s: float = 0.25) -> Dict[str, Any]:
    """Open the board, describe it, read both encoders for a while, write
    zero torque.  Never applies torque.  Works before the rig is calibrated:
    values not set yet are named, and the degrees then assume the stand-ins."""
    missing = missing_rig_values(cfg)
    be = open_backend(cfg, calibrated=False)
    emit(be.describe().rstrip())
    if missing:
        emit(
            "not calibrated yet: "
            + ", ".join(f"backend.s626.{k}" for k in missing)
            + "; the degrees below use the stand-ins "
            + ", ".join(
                f"{k}={STAND_INS[k]}"
                for k in missing
                if k in ("counts_per_rev", "encoder_signs", "pendulum_at_start")
            )
        )
    be.safe_off()
    end = time.monotonic() + seconds
    last: List[float] = [0.0, 0.0]
    n = 0
    while True:
        q = be.read_positions()
        counts, raw = be.counts()
        emit(
            f"  arm {counts[0]:+8d} counts {math.degrees(q[0]):+9.2f} deg   "
            f"pendulum {counts[1]:+8d} counts {math.degrees(q[1]):+9.2f} deg   "
            f"(raw 0x{raw[0]:06x} 0x{raw[1]:06x})"
        )
        last = q
        n += 1
        if time.monotonic() >= end:
            break
        time.sleep(interval_s)
    be.safe_off()
    emit(f"zero torque written (DAC code {lib.FR_S626_DAC_ZERO}); last tau {be.last_tau:g} N·m")
    return {"readings": n, "q": last}
