"""A validated config turned into the C core's parameter structs.

The one place that knows both the YAML names and the C struct fields.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Tuple

from .core import ffi, lib

Config = Dict[str, Any]

CTRL_KIND = {"none": lib.FR_CTRL_NONE, "fl": lib.FR_CTRL_FL, "pid": lib.FR_CTRL_PID,
             "ot": lib.FR_CTRL_OT}
OT_VARIANT = {"printed": lib.FR_OT_PRINTED, "exact": lib.FR_OT_EXACT}
VEL_METHOD = {"difference": lib.FR_VEL_DIFFERENCE, "filtered": lib.FR_VEL_FILTERED}
REF_SHAPE = {"sine": lib.FR_REF_SINE, "constant": lib.FR_REF_CONSTANT}


def theta(cfg: Config) -> list:
    return [cfg["model"][f"theta{i}"] for i in range(1, 10)]


def fill_model(p: Any, cfg: Config) -> None:
    p.theta = theta(cfg)
    p.beta = cfg["model"]["beta"]


def loop_params(cfg: Config) -> Any:
    lp = ffi.new("fr_loop_params *")
    lp.period_s = cfg["loop"]["period_s"]
    fill_model(lp.model, cfg)
    c = cfg["controller"]
    lp.ctrl.kind = CTRL_KIND[c["kind"]]
    lp.ctrl.fl.kp = c["fl"]["kp"]
    lp.ctrl.fl.delta1 = c["fl"]["delta1"]
    lp.ctrl.fl.delta2 = c["fl"]["delta2"]
    lp.ctrl.pid.k_pd = c["pid"]["k_pd"]
    lp.ctrl.pid.k_i = c["pid"]["k_i"]
    ot = c["ot"]
    lp.ctrl.ot.r_star, lp.ctrl.ot.h = ot["r_star"], ot["h"]
    lp.ctrl.ot.k1, lp.ctrl.ot.k2, lp.ctrl.ot.k3 = ot["k1"], ot["k2"], ot["k3"]
    lp.ctrl.ot.variant = OT_VARIANT[ot["variant"]]
    lp.vel.method = VEL_METHOD[cfg["velocity"]["method"]]
    lp.vel.cutoff_hz = cfg["velocity"]["cutoff_hz"]
    r = cfg["reference"]
    lp.ref.shape = REF_SHAPE[r["shape"]]
    lp.ref.amplitude_rad = r["amplitude_rad"]
    lp.ref.omega_rad_s = r["omega_rad_s"]
    lp.ref.offset_rad = r["offset_rad"]
    lp.ramp_s = r["ramp_s"]
    return lp


def safety_params(cfg: Config) -> Any:
    s = cfg["safety"]
    sp = ffi.new("fr_safety_params *")
    sp.q1_limit_rad = s["q1_limit_rad"]
    sp.q2_limit_rad = s["q2_limit_rad"]
    sp.dq1_limit_rad_s = s["dq1_limit_rad_s"]
    sp.dq2_limit_rad_s = s["dq2_limit_rad_s"]
    sp.jump_limit_rad = s["jump_limit_rad"]
    sp.tau_max_nm = s["tau_max_nm"]
    sp.max_consecutive_overruns = s["max_consecutive_overruns"]
    period = cfg["loop"]["period_s"]
    sp.heartbeat_timeout_ticks = int(math.ceil(s["heartbeat_timeout_s"] / period))
    sp.stale_timeout_ticks = int(math.ceil(s["encoder_stale_s"] / period))
    return sp


def plant_theta(cfg: Config) -> Tuple[List[float], float]:
    """(theta1..theta9, beta) of the simulated rig: each ``plant.model`` value,
    or the controllers' ``model`` value where it is null (not set)."""
    pm = cfg["plant"].get("model") or {}
    th = [cfg["model"][f"theta{i}"] if pm.get(f"theta{i}") is None else pm[f"theta{i}"]
          for i in range(1, 10)]
    beta = cfg["model"]["beta"] if pm.get("beta") is None else pm["beta"]
    return th, beta


def plant_params(cfg: Config) -> Any:
    pl = cfg["plant"]
    pp = ffi.new("fr_plant_params *")
    pp.model.theta, pp.model.beta = plant_theta(cfg)
    pp.substeps = pl["substeps"]
    pp.counts_per_rev = pl["counts_per_rev"]
    pp.tau_max_nm = pl["tau_max_nm"]
    x0 = pl["initial_state"]
    pp.x0 = [x0["q1_rad"], x0["q2_rad"], x0["dq1_rad_s"], x0["dq2_rad_s"]]
    return pp


def n_ticks(cfg: Config) -> int:
    """Ticks k = 0..N for a run of duration_s: N + 1 records."""
    return int(round(cfg["experiment"]["duration_s"] / cfg["loop"]["period_s"])) + 1


def batch_exp(e: Any, cfg: Config) -> None:
    """Fill one fr_batch_exp (csrc/batch.c) from a validated config: the
    experiment `run --free-run` runs (heartbeat off, as experiment.free_run)."""
    free = {**cfg, "safety": {**cfg["safety"], "heartbeat_timeout_s": 0.0}}
    e.loop = loop_params(free)[0]
    e.safety = safety_params(free)[0]
    e.plant = plant_params(free)[0]
    e.n_ticks = n_ticks(free)
    e.window_s = list(free["experiment"]["window_s"])
