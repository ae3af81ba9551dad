"""The serial link as a backend unit (hw/backends.py): what the rest of the
package may ask of it.  The link itself: :mod:`furuta_rt.hw.link` (params,
the emulated device, the backend, the probe) and csrc/backend_link.c; its
calibration: :mod:`furuta_rt.hw.link_cal`; the protocol: docs/link-protocol.md."""

from __future__ import annotations

import math
import os
from typing import Any, Dict, List, Optional

from furuta_rt.config.findings import Finding
from furuta_rt.config.types import Config
from furuta_rt.hw import link, link_cal
from furuta_rt.hw.backends import BackendKind


def _emulated(cfg: Config) -> bool:
    return bool(cfg.backend.link.emulated.enabled)


def _lockstep(cfg: Config) -> bool:
    """The emulated device on its "ticks" time base: one period per command."""
    return _emulated(cfg) and cfg.backend.link.emulated.time_base == "ticks"


def _open(cfg: Config, starting: bool, calibrated: bool) -> link.LinkBackend:
    # the board reports its own counts per revolution and output scale at the
    # handshake: nothing to stand in for when calibrated=False (safe-off)
    return link.open_backend(cfg)


def _resolution(cfg: Config) -> List[float]:
    """The configured (or emulated) encoders'; [0, 0] when the board's own
    counts are taken at the handshake (a Kalman design then is refused by
    :func:`_findings`: it must know the encoders before the board is open)."""
    cpr = link.counts_per_rev(cfg)
    if cpr is None:
        return [0.0, 0.0]
    return [2.0 * math.pi / float(c) for c in cpr]


def _findings(cfg: Config, purpose: str) -> List[Finding]:
    lk = cfg.backend.link
    out: List[Finding] = []
    if any(s not in (1, -1) for s in lk.encoder_signs):
        out.append(
            Finding(
                "error",
                "backend.link.encoder_signs",
                lk.encoder_signs,
                "+1 or -1 for each joint",
            )
        )
    if lk.torque_sign not in (1, -1):
        out.append(Finding("error", "backend.link.torque_sign", lk.torque_sign, "+1 or -1"))
    period = cfg.loop.period_s
    if lk.watchdog_s < 2 * period:
        out.append(
            Finding(
                "error",
                "backend.link.watchdog_s",
                lk.watchdog_s,
                f">= 2 periods ({2 * period:g} s): one late command must not trip the device",
            )
        )
    em = lk.emulated
    if em.enabled and cfg.safety.tau_max_nm > em.output_max_nm:
        out.append(
            Finding(
                "warning",
                "safety.tau_max_nm",
                cfg.safety.tau_max_nm,
                f"<= backend.link.emulated.output_max_nm = {em.output_max_nm:g} (the "
                "host's clamp should bind before the device's)",
            )
        )
    if cfg.velocity.method == "kalman" and link.counts_per_rev(cfg) is None:
        out.append(
            Finding(
                "error",
                "backend.link.counts_per_rev",
                None,
                "[arm, pendulum] counts per revolution: velocity.method kalman is designed "
                "for the encoders' resolution before the board is opened (hw probe prints "
                "the board's)",
            )
        )
    if purpose == "check" and not em.enabled and not os.path.exists(lk.device):
        out.append(
            Finding(
                "warning",
                "backend.link.device",
                lk.device,
                "a serial device of this machine: it does not exist here, so `run` and "
                "`daemon` would not open the link (is the board plugged in? is this the rig?)",
            )
        )
    return out


def _hanging_start(cfg: Config) -> Dict[str, Any]:
    # the emulated device's plant starts from plant.initial_state (hanging
    # there already): the link's zero must say so too
    return {"backend.link.pendulum_at_start": "hanging"} if _emulated(cfg) else {}


def _hanging_start_problem(cfg: Config) -> Optional[str]:
    if _emulated(cfg) or cfg.backend.link.pendulum_at_start == "hanging":
        return None
    return (
        "backend.link.pendulum_at_start: identification needs 'hanging' (the "
        "pendulum hangs at rest when the link opens)"
    )


def _read_lag_ticks(cfg: Config) -> int:
    """A record's positions were sampled when the previous tick's command
    arrived (csrc/backend_link.c), but on the emulated device's ticks time
    base, which steps its plant a period before it samples."""
    return 0 if _lockstep(cfg) else 1


def _probe_errors(cfg: Config) -> List[Finding]:
    """The link's errors but the resolution the probe is there to show."""
    return [
        f
        for f in _findings(cfg, "probe")
        if f.level == "error" and f.path != "backend.link.counts_per_rev"
    ]


KIND = BackendKind(
    name="link",
    label=lambda cfg: "backend link (emulated device)" if _emulated(cfg) else "backend link",
    open=_open,
    resolution_rad=_resolution,
    virtual_time=_lockstep,
    drives_hardware=lambda cfg: not _emulated(cfg),
    needs_heartbeat=True,
    batchable=False,
    # the round trip it measures (command sent -> answer received) is the
    # loop's I/O round trip (csrc/backend.h FR_BK_OWN_RTT)
    timed_io=True,
    findings=_findings,
    hanging_start=_hanging_start,
    hanging_start_problem=_hanging_start_problem,
    read_lag_ticks=_read_lag_ticks,
    probe=link.probe,
    probe_errors=_probe_errors,
    # hw calibrate's guided procedure, through the link (hw/link_cal.py)
    calibrate=link_cal.PORT,
)
