"""Validation of a whole program config beyond the schema: the values that
only make sense together (limits against the controller's singular region,
the tuning condition (48), windows inside the run, rig values a hardware
backend needs).  Each finding names the key path, the value and what is
allowed.  Run by every command before anything moves, and by
``furuta-rt check``.
"""

from __future__ import annotations

import math
import os
from typing import Any, Dict, List, Sequence

from furuta_rt import config, controllers, params
from furuta_rt.config import (
    ConfigError,
    apply_override,
    blame,
    budget,
    layers,
    override_paths,
    parse_document,
)
from furuta_rt.config.findings import Finding
from furuta_rt.config.frozen import build
from furuta_rt.config.schema import validate
from furuta_rt.config.types import Config
from furuta_rt.hw import backends, plant


def singular_q2(cfg: Config) -> float:
    """The |q2| (rad) where the configured controller becomes singular (inf if never)."""
    kind = controllers.get(cfg.controller.kind)
    section = config.controller_section(cfg, kind.name) if kind.keys else None
    q = kind.singular(params.theta(cfg), section)
    return math.inf if q is None else q


def tuning_checks(cfg: Config) -> Dict[str, Any]:
    """The tuning checks of the configured controller (:mod:`furuta_rt.controllers.tuning`)."""
    kind = cfg.controller.kind
    return {"controller": kind, **controllers.get(kind).checks(cfg, params.theta(cfg))}


def tuning_for_check(cfg: Config, found: Sequence[Finding]) -> Dict[str, Any]:
    """The tuning checks as `check` shows them beside the findings: not
    computed for an invalid model (theta4 >= theta3 makes g_z singular), and
    a numerical failure reported as a verdict, never raised."""
    kind = cfg.controller.kind
    if any(f.level == "error" and f.path.startswith("model.") for f in found):
        return {
            "controller": kind,
            "verdicts": ["not computed: the model is invalid (see the errors)"],
        }
    try:
        return tuning_checks(cfg)
    except (ArithmeticError, ValueError) as e:  # numpy's LinAlgError is a ValueError
        return {"controller": kind, "verdicts": [f"not computed: {type(e).__name__}: {e}"]}


def findings(cfg: Config, purpose: str = "check") -> List[Finding]:
    """Every cross-field problem of a schema-valid config; ``purpose``
    (config/budget.py: check, run, free_run, daemon, set) selects which of a
    run's costs count."""
    out: List[Finding] = []
    add = out.append
    kind = cfg.controller.kind
    s = cfg.safety
    th = params.theta(cfg)

    if th[3] >= th[2]:
        add(
            Finding(
                "error",
                "model.theta4",
                th[3],
                f"< theta3 = {th[2]:g}: with theta4 >= theta3, g_z1 + g_z2 < 0 nowhere "
                "(eq. 14) and tau_fl has no valid region",
            )
        )
    model_ok = th[3] < th[2]  # else g_z is singular and what follows from it meaningless
    q2s = singular_q2(cfg) if model_ok else math.inf
    hanging = controllers.get(kind).hanging  # no q2 limit, no upright catch
    if s.q2_limit_rad >= q2s and not hanging:
        what = controllers.get(kind).singular_what
        add(Finding("error", "safety.q2_limit_rad", s.q2_limit_rad, f"< {q2s:.4f} rad, {what}"))
    # the configured kind's own cross-field problems (controllers/<kind>.py)
    out += [Finding(*issue) for issue in controllers.get(kind).findings(cfg, th)]
    if cfg.arming.catch_q2_rad >= s.q2_limit_rad and not hanging:
        add(
            Finding(
                "error",
                "arming.catch_q2_rad",
                cfg.arming.catch_q2_rad,
                f"< safety.q2_limit_rad = {s.q2_limit_rad:g}: arming must happen inside the limits",
            )
        )
    t1, t2 = cfg.experiment.window_s
    dur = cfg.experiment.duration_s
    if not (t1 < t2 <= dur + 1e-9):
        add(
            Finding(
                "error",
                "experiment.window_s",
                [t1, t2],
                f"t1 < t2 <= experiment.duration_s = {dur:g} (`run --duration S` "
                "moves the window with the duration)",
            )
        )
    out.extend(reference_findings(cfg))
    cpu, ncpu = cfg.loop.cpu, os.cpu_count() or 1
    if cpu >= ncpu:
        add(Finding("error", "loop.cpu", cpu, f"-1 (any) or a CPU of this machine, 0..{ncpu - 1}"))
    cap = cfg.loop.ring_capacity
    if cap & (cap - 1):
        add(Finding("error", "loop.ring_capacity", cap, "a power of two"))
    hb = s.heartbeat_timeout_s
    sp = cfg.daemon.supervise_period_s
    if 0 < hb < 5 * sp:
        add(
            Finding(
                "error",
                "safety.heartbeat_timeout_s",
                hb,
                f">= 5 x daemon.supervise_period_s = {5 * sp:g} s (or 0 = off)",
            )
        )
    backend = backends.of(cfg)
    if backend.needs_heartbeat and hb == 0:
        add(
            Finding(
                "error",
                "safety.heartbeat_timeout_s",
                hb,
                "> 0 with a hardware backend: a stalled supervisor must trip the loop",
            )
        )
    out.extend(commissioning_findings(cfg))
    v = cfg.velocity
    if v.method == "kalman" and v.kalman.model == "plant" and backend.drives_hardware(cfg):
        add(
            Finding(
                "warning",
                "velocity.kalman.model",
                "plant",
                "'acceleration' until model.theta1..9 are identified on this rig: the plant "
                "model predicts with them, and a wrong model biases the velocity estimate "
                "(docs/velocity.md)",
            )
        )
    out.extend(swing_up_findings(cfg, q2s))
    out.extend(budget.findings(cfg, purpose, backends.plant_substeps(cfg)))
    out.extend(backends.findings(cfg, purpose))
    return out


def commissioning_findings(cfg: Config) -> List[Finding]:
    """The multisine reference, the simulated rig's own model (plant.model)."""
    out: List[Finding] = []
    ms = cfg.reference.multisine
    n = len(ms.amplitudes_rad)
    if cfg.reference.shape == "multisine" and not 1 <= n <= 16:
        out.append(
            Finding(
                "error",
                "reference.multisine.amplitudes_rad",
                ms.amplitudes_rad,
                "1 to 16 tones with reference.shape: multisine",
            )
        )
    for key, values in (("frequencies_hz", ms.frequencies_hz), ("phases_rad", ms.phases_rad)):
        if len(values) != n:
            out.append(
                Finding(
                    "error",
                    f"reference.multisine.{key}",
                    values,
                    f"as many values as reference.multisine.amplitudes_rad ({n})",
                )
            )
    th, _ = plant.plant_theta(cfg)
    if not th[0] * th[3] > th[2] ** 2:
        out.append(
            Finding(
                "error",
                "plant.model",
                {f"theta{i + 1}": th[i] for i in (0, 2, 3)},
                "theta1·theta4 > theta3² for the simulated rig (M positive definite; "
                "otherwise M(q) is singular at q2 = 0)",
            )
        )
    return out


def swing_up_findings(cfg: Config, q2_singular: float) -> List[Finding]:
    """The swing-up's bounds against the limits, when a swing-up is used
    (arming.mode: swing_up, safety.on_q2_limit: swing_up or swing_up.let_down)."""
    out: List[Finding] = []
    su, s = cfg.swing_up, cfg.safety
    fall_back = s.on_q2_limit == "swing_up"
    if not (cfg.arming.mode == "swing_up" or fall_back or su.let_down):
        return out
    catch = params.swingup_gains.catch_q2(cfg)  # null: derived, inside the bound
    if catch >= s.q2_limit_rad:
        out.append(
            Finding(
                "error",
                "swing_up.catch_q2_rad",
                catch,
                f"< safety.q2_limit_rad = {s.q2_limit_rad:g}: the catch must "
                "happen inside the limits",
            )
        )
    if s.q1_limit_rad > 0 and su.travel_rad > s.q1_limit_rad:
        out.append(
            Finding(
                "error",
                "swing_up.travel_rad",
                su.travel_rad,
                f"<= safety.q1_limit_rad = {s.q1_limit_rad:g}: the swing-up's arm "
                "travel must lie inside the arm limit",
            )
        )
    if su.tau_max_nm > s.tau_max_nm:
        out.append(
            Finding(
                "warning",
                "swing_up.tau_max_nm",
                su.tau_max_nm,
                f"<= safety.tau_max_nm = {s.tau_max_nm:g} (the clamp binds first)",
            )
        )
    if fall_back:
        fb = s.q2_limit_rad if su.fall_back_q2_rad is None else su.fall_back_q2_rad
        if not catch < fb < q2_singular:
            out.append(
                Finding(
                    "error",
                    "swing_up.fall_back_q2_rad",
                    fb,
                    f"> swing_up.catch_q2_rad = {catch:g} and < "
                    f"{q2_singular:.4f} rad, where the controller is singular "
                    "(null = safety.q2_limit_rad)",
                )
            )
    return out


def reference_findings(cfg: Config) -> List[Finding]:
    """The reference must fit inside the hard limits it would trip: its
    largest |q_d1| inside safety.q1_limit_rad, its largest speed inside
    safety.dq1_limit_rad_s; a filtered estimate's cutoff below Nyquist."""
    out: List[Finding] = []
    r, s = cfg.reference, cfg.safety
    # a multisine is the identification excitation: `identify` predicts its travel,
    # speed and torque against the limits itself (study/identify.py, check_limits)
    amp = r.amplitude_rad if r.shape == "sine" else 0.0
    peak = abs(r.offset_rad) + amp
    lim = s.q1_limit_rad
    if lim > 0 and peak >= lim:
        big = amp >= abs(r.offset_rad)
        what = "reference.amplitude_rad" if big else "reference.offset_rad"
        out.append(
            Finding(
                "error",
                what,
                r.amplitude_rad if big else r.offset_rad,
                f"|offset_rad| + amplitude_rad < safety.q1_limit_rad = {lim:g} "
                f"(here {peak:g} rad): the reference must stay inside the arm's limit",
            )
        )
    speed = amp * r.omega_rad_s
    dlim = s.dq1_limit_rad_s
    if dlim > 0 and speed >= dlim:
        out.append(
            Finding(
                "error",
                "reference.omega_rad_s",
                r.omega_rad_s,
                f"amplitude_rad x omega_rad_s < safety.dq1_limit_rad_s = {dlim:g} "
                f"(here {speed:g} rad/s): tracking it would trip the speed limit",
            )
        )
    v = cfg.velocity
    nyq = 0.5 / cfg.loop.period_s
    if v.method == "filtered" and v.cutoff_hz >= nyq:
        out.append(
            Finding(
                "error",
                "velocity.cutoff_hz",
                v.cutoff_hz,
                f"< {nyq:g} Hz, half the loop rate (Nyquist)",
            )
        )
    return out


class ConfigErrors(ValueError):
    """Several config errors at once."""

    def __init__(self, errors: Sequence[ConfigError]) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(str(e) for e in self.errors))


def check_text(text: str, overrides: Sequence[str] = (), source: str = "") -> tuple:
    """(cfg or None, schema errors, findings) for `furuta-rt check`: every
    problem at once; the errors of keys given with --set say so."""

    try:
        raw = parse_document(text, source)
    except ConfigError as e:
        return None, [e], []
    return check_raw(raw, overrides, source)


def check_raw(raw: Any, overrides: Sequence[str] = (), source: str = "") -> tuple:
    """check_text of a parsed document (config/layers.py: merged layers)."""
    errors: List[ConfigError] = []
    if raw is None:
        raw = {}
    if isinstance(raw, dict):
        for ov in overrides:
            try:
                apply_override(raw, ov)
            except ConfigError as e:
                errors.append(e)
    paths = override_paths(overrides)
    cfg = build(validate(raw, source=source, errors=errors))
    errors = [blame(e, paths) for e in errors]
    if errors:
        return cfg, errors, []
    return cfg, [], findings(cfg)


def require_valid(
    cfg: Config, source: str = "", overrides: Sequence[str] = (), purpose: str = "check"
) -> List[Finding]:
    """Raise ConfigErrors for every error finding (those of keys given in
    ``overrides`` said to come from --set); return the warnings."""
    found = findings(cfg, purpose)
    paths = override_paths(overrides)
    errs = [blame(f.as_error(source), paths) for f in found if f.level == "error"]
    if errs:
        raise ConfigErrors(errs)
    return [f for f in found if f.level == "warning"]


def check_files(config_path: Any, overrides: Sequence[str] = ()) -> tuple:
    """:func:`check_text` for one or more layered files (config/layers.py):
    (cfg or None, schema errors, findings), each error naming its file."""
    files = layers.paths_of(config_path)
    if len(files) == 1:
        return check_text(layers.read_text(files[0]), overrides, files[0])
    try:
        raw, raws = layers.merged_raw(files)
    except ConfigError as e:
        return None, [e], []
    cfg, errors, found = check_raw(raw, overrides, " + ".join(files))
    return cfg, [layers.owner(e, files, raws) for e in errors], found
