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
from dataclasses import dataclass
from typing import Any, Dict, List, Sequence

from . import analysis
from .config import ConfigError, load_config_text, validate

Config = Dict[str, Any]


@dataclass(frozen=True)
class Finding:
    level: str  # "error" or "warning"
    path: str
    value: Any
    allowed: str

    def __str__(self) -> str:
        return f"{self.level}: {self.path}: got {self.value!r}; allowed: {self.allowed}"

    def as_error(self, source: str = "") -> ConfigError:
        return ConfigError(self.path, self.value, self.allowed, source)


def _theta(cfg: Config) -> List[float]:
    return [cfg["model"][f"theta{i}"] for i in range(1, 10)]


def singular_q2(cfg: Config) -> float:
    """The |q2| where the configured controller becomes singular (inf if none)."""
    th = _theta(cfg)
    kind = cfg["controller"]["kind"]
    if kind == "fl":
        return analysis.fl_region_q2(th)
    if kind == "ot":
        ot = cfg["controller"]["ot"]
        q = analysis.ot_singular_q2(th, ot["r_star"], ot["h"], ot["variant"])
        return math.inf if q is None else q
    return math.inf


def findings(cfg: Config) -> List[Finding]:
    """Every cross-field problem of a schema-valid config."""
    out: List[Finding] = []
    add = out.append
    kind = cfg["controller"]["kind"]
    s = cfg["safety"]
    th = _theta(cfg)

    if th[3] >= th[2]:
        add(Finding("error", "model.theta4", th[3],
                    f"< theta3 = {th[2]:g}: with theta4 >= theta3, g_z1 + g_z2 < 0 nowhere "
                    "(eq. 14) and tau_fl has no valid region"))
    q2s = singular_q2(cfg)
    if s["q2_limit_rad"] >= q2s:
        what = {"fl": "arccos(theta4/theta3), where tau_fl is singular (eq. 14)",
                "ot": "the |q2| where the denominator of G(q2) in tau_ot vanishes"}[kind]
        add(Finding("error", "safety.q2_limit_rad", s["q2_limit_rad"],
                    f"< {q2s:.4f} rad, {what}"))
    if kind == "pid" and s["q2_limit_rad"] >= math.pi / 2:
        add(Finding("error", "safety.q2_limit_rad", s["q2_limit_rad"],
                    "< pi/2 rad: beyond that the pendulum is below the horizontal"))
    if kind == "fl":
        fl = cfg["controller"]["fl"]
        k2 = analysis.kappa2(th, fl["delta1"])
        if k2 is not None and not fl["delta2"] > k2:
            level = "warning" if fl["allow_untuned"] else "error"
            add(Finding(level, "controller.fl.delta2", fl["delta2"],
                        f"> kappa2 = {k2:.4f} of eq. (66) for delta1 = {fl['delta1']:g}: the tuning "
                        "condition (48) that makes A of eq. (64) Hurwitz"
                        + ("" if fl["allow_untuned"] else
                           " (set controller.fl.allow_untuned: true to run anyway)")))
    if cfg["arming"]["catch_q2_rad"] >= s["q2_limit_rad"]:
        add(Finding("error", "arming.catch_q2_rad", cfg["arming"]["catch_q2_rad"],
                    f"< safety.q2_limit_rad = {s['q2_limit_rad']:g}: arming must happen inside the limits"))
    t1, t2 = cfg["experiment"]["window_s"]
    dur = cfg["experiment"]["duration_s"]
    if not (t1 < t2 <= dur + 1e-9):
        add(Finding("error", "experiment.window_s", [t1, t2],
                    f"t1 < t2 <= experiment.duration_s = {dur:g}"))
    cpu, ncpu = cfg["loop"]["cpu"], os.cpu_count() or 1
    if cpu >= ncpu:
        add(Finding("error", "loop.cpu", cpu, f"-1 (any) or a CPU of this machine, 0..{ncpu - 1}"))
    cap = cfg["loop"]["ring_capacity"]
    if cap & (cap - 1):
        add(Finding("error", "loop.ring_capacity", cap, "a power of two"))
    hb = s["heartbeat_timeout_s"]
    sp = cfg["daemon"]["supervise_period_s"]
    if 0 < hb < 5 * sp:
        add(Finding("error", "safety.heartbeat_timeout_s", hb,
                    f">= 5 x daemon.supervise_period_s = {5 * sp:g} s (or 0 = off)"))
    if cfg["backend"]["kind"] != "sim" and hb == 0:
        add(Finding("error", "safety.heartbeat_timeout_s", hb,
                    "> 0 with a hardware backend: a stalled supervisor must trip the loop"))
    if cfg["safety"]["tau_max_nm"] > cfg["plant"]["tau_max_nm"] and cfg["backend"]["kind"] == "sim":
        add(Finding("warning", "safety.tau_max_nm", cfg["safety"]["tau_max_nm"],
                    f"<= plant.tau_max_nm = {cfg['plant']['tau_max_nm']:g} (the simulated amplifier "
                    "saturates first)"))
    out.extend(plant_model_findings(cfg))
    out.extend(backend_findings(cfg))
    return out


def plant_model_findings(cfg: Config) -> List[Finding]:
    """The simulated rig's M(q) (plant.model, else model) must be positive
    definite at every q2: det M >= theta1 theta4 - theta3^2 > 0."""
    from .params import plant_theta

    b = cfg["backend"]
    simulated = b["kind"] == "sim" or b["s626"]["library"] == "simulated"
    th, _ = plant_theta(cfg)
    if th[0] * th[3] - th[2] ** 2 > 0 or not simulated:
        return []
    return [Finding("error", "plant.model", {"theta1": th[0], "theta3": th[2], "theta4": th[3]},
                    f"theta1·theta4 > theta3² (got {th[0] * th[3]:.6g} <= {th[2] ** 2:.6g}): "
                    "otherwise M(q) of the simulated rig is singular at q2 = 0")]


def backend_findings(cfg: Config) -> List[Finding]:
    """Rig values a hardware backend needs (see furuta_rt.backends)."""
    from . import backends

    return backends.findings(cfg)


class ConfigErrors(ValueError):
    """Several config errors at once."""

    def __init__(self, errors: Sequence[ConfigError]) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(str(e) for e in self.errors))


def check_text(text: str, overrides: Sequence[str] = (), source: str = "") -> tuple:
    """(cfg or None, schema errors, findings) for `furuta-rt check`."""
    from .config import apply_override
    import yaml

    errors: List[ConfigError] = []
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError:
        try:
            load_config_text(text, overrides, source)
        except ConfigError as e:
            return None, [e], []
        raise
    if raw is None:
        raw = {}
    if isinstance(raw, dict):
        for ov in overrides:
            try:
                apply_override(raw, ov)
            except ConfigError as e:
                errors.append(e)
    cfg = validate(raw, source=source, errors=errors)
    if errors:
        return cfg, errors, []
    return cfg, [], findings(cfg)


def require_valid(cfg: Config, source: str = "") -> List[Finding]:
    """Raise ConfigErrors for every error finding; return the warnings."""
    found = findings(cfg)
    errs = [f.as_error(source) for f in found if f.level == "error"]
    if errs:
        raise ConfigErrors(errs)
    return [f for f in found if f.level == "warning"]
