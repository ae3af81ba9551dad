"""A validated config turned into the C core's parameter structs.

The one place that knows both the YAML names and the C struct fields.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping

from furuta_rt import controllers
from furuta_rt.core import ffi, lib

Config = Dict[str, Any]

VEL_METHOD = {"difference": lib.FR_VEL_DIFFERENCE, "filtered": lib.FR_VEL_FILTERED}
REF_SHAPE = {"sine": lib.FR_REF_SINE, "constant": lib.FR_REF_CONSTANT}


def theta(cfg: Mapping[str, Any]) -> List[float]:
    """theta1..theta9 of the controllers' model (model.*): the one reader of them."""
    return [float(cfg["model"][f"theta{i}"]) for i in range(1, 10)]


def fill_model(p: Any, cfg: Config) -> None:
    p.theta = theta(cfg)
    p.beta = cfg["model"]["beta"]


def loop_params(cfg: Config) -> Any:
    lp = ffi.new("fr_loop_params *")
    lp.period_s = cfg["loop"]["period_s"]
    fill_model(lp.model, cfg)
    controllers.fill(lp.ctrl, cfg)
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
    sp.stuck_limit_rad = s["encoder_stuck_rad"]
    return sp


def plant_params(cfg: Config) -> Any:
    pl = cfg["plant"]
    pp = ffi.new("fr_plant_params *")
    fill_model(pp.model, cfg)
    pp.substeps = pl["substeps"]
    pp.counts_per_rev = pl["counts_per_rev"]
    pp.tau_max_nm = pl["tau_max_nm"]
    x0 = pl["initial_state"]
    pp.x0 = [x0["q1_rad"], x0["q2_rad"], x0["dq1_rad_s"], x0["dq2_rad_s"]]
    return pp


def n_ticks(cfg: Config) -> int:
    """Ticks k = 0..N for a run of duration_s: N + 1 records."""
    return int(round(cfg["experiment"]["duration_s"] / cfg["loop"]["period_s"])) + 1
