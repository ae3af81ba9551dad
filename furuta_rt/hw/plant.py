"""The simulated plant's parameters (``plant.*``): the C plant the sim backend
steps and the simulated Sensoray board drives."""

from __future__ import annotations

from typing import Any, List, Tuple

from furuta_rt import config
from furuta_rt.config.types import Config
from furuta_rt.core import ffi


def plant_theta(cfg: Config) -> Tuple[List[float], float]:
    """The simulated rig's theta1..theta9 and beta: plant.model.<key>, or
    model.<key> where that is null (the controllers always use `model`)."""
    th = [
        float(m if p is None else p)
        for m, p in zip(config.model_theta(cfg), config.plant_model_theta(cfg))
    ]
    pb = cfg.plant.model.beta
    beta = cfg.model.beta if pb is None else pb
    return th, float(beta)


def plant_params(cfg: Config) -> Any:
    pl = cfg.plant
    pp = ffi.new("fr_plant_params *")
    pp.model.theta, pp.model.beta = plant_theta(cfg)
    pp.substeps = pl.substeps
    pp.counts_per_rev = pl.counts_per_rev
    pp.tau_max_nm = pl.tau_max_nm
    x0 = pl.initial_state
    pp.x0 = [x0.q1_rad, x0.q2_rad, x0.dq1_rad_s, x0.dq2_rad_s]
    return pp
