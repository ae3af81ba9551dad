"""The environments' settings: a project config with overrides, the control
period, and the C spec (``fr_venv_spec``, csrc/vecenv.h) of one episode.

The config is the project's own (:func:`furuta_rt.config.load_config` and
its schema: an unknown or bad override key is the loader's error naming it),
so an environment runs the tick that config would run on the rig: its tick
period (``loop.period_s``), velocity estimate, encoders, limits and plant.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

from furuta_rt import params
from furuta_rt.config import (
    ConfigError,
    apply_override,
    blame,
    load_config_text,
    read_text,
    replace,
)
from furuta_rt.config.types import Config
from furuta_rt.core import ffi, lib
from furuta_rt.hw import plant as hw_plant

Overrides = Union[None, Mapping[str, Any], Sequence[str]]

#: a control period is a whole number of ticks to within this (relative)
PERIOD_TOL = 1e-9


def assignments(overrides: Overrides) -> List[str]:
    """``{"a.b": v}`` or ``["a.b=v"]`` as ``--set`` assignments (the value
    written as JSON, which YAML reads back as it was)."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        out = []
        for k, v in overrides.items():
            if not isinstance(k, str):
                raise ConfigError(
                    "overrides", k, "dotted key paths as strings, e.g. 'plant.substeps'"
                )
            out.append(f"{k}={json.dumps(v)}")
        return out
    if isinstance(overrides, str):
        raise ConfigError("overrides", overrides, "a mapping or a list of 'KEY.PATH=VALUE'")
    return [str(a) for a in overrides]


#: the environments' own config when none is given: the defaults (the
#: paper's Table I rig) integrated by RK4 at the 1 ms tick, one substep (the
#: accuracy figures in docs/envs.md); a config file given is taken as it is
DEFAULT_TEXT = "plant:\n  substeps: 1\n"


def load(config: Union[None, str, Path], overrides: Overrides = None) -> Config:
    """The validated config: the file ``config`` (None: DEFAULT_TEXT) with
    ``overrides`` applied as ``--set`` applies them."""
    sets = assignments(overrides)
    text = DEFAULT_TEXT if config is None else read_text(config)
    source = "<defaults>" if config is None else str(config)
    try:
        return load_config_text(text, sets, source=source)
    except ConfigError as e:
        raise blame(e, [a.partition("=")[0].strip() for a in sets], "overrides") from None


def validate_overrides(overrides: Overrides) -> None:
    """Each override key an existing key path (the loader's error otherwise)."""
    for a in assignments(overrides):
        apply_override({}, a, source="overrides")


def ticks_per_step(cfg: Config, control_period_s: float) -> int:
    """The control period as a whole number (>= 1) of ticks of loop.period_s,
    or a ConfigError naming control_period_s."""
    tick = float(cfg.loop.period_s)
    try:
        cp = float(control_period_s)
    except (TypeError, ValueError):
        cp = math.nan
    k = round(cp / tick) if math.isfinite(cp) and cp > 0 else 0
    if k < 1 or abs(k * tick - cp) > PERIOD_TOL * max(cp, tick):
        raise ConfigError(
            "control_period_s",
            control_period_s,
            f"a positive multiple of the tick loop.period_s = {tick:g} s (e.g. {tick * 10:g})",
        )
    return int(k)


@dataclass(frozen=True)
class Plant:
    """What one episode's simulated rig is (the sampled or configured values)."""

    theta: tuple  #: theta1..theta9 of the plant
    beta: float
    counts_per_rev: int
    delay_ticks: int
    torque_gain: float
    torque_offset_nm: float
    x0: tuple  #: q1, q2 (rad), dq1, dq2 (rad/s)

    def as_info(self) -> Dict[str, Any]:
        return {
            "theta": list(self.theta),
            "beta": self.beta,
            "counts_per_rev": self.counts_per_rev,
            "delay_ticks": self.delay_ticks,
            "torque_gain": self.torque_gain,
            "torque_offset_nm": self.torque_offset_nm,
            "initial_state": list(self.x0),
        }


def nominal_plant(cfg: Config, x0: Optional[Sequence[float]] = None) -> Plant:
    th, beta = hw_plant.plant_theta(cfg)
    s = cfg.plant.initial_state
    x = x0 if x0 is not None else (s.q1_rad, s.q2_rad, s.dq1_rad_s, s.dq2_rad_s)
    return Plant(tuple(th), beta, int(cfg.plant.counts_per_rev), 0, 1.0, 0.0, tuple(map(float, x)))


class SpecTemplate:
    """The C spec of a config for a task, filled once; :meth:`fill` writes one
    episode's plant into a copy."""

    def __init__(
        self,
        cfg: Config,
        base_controller: Optional[str],
        q2_limit: bool,
        episode_s: float,
        reward_w: Sequence[float],
    ) -> None:
        # free-run as a sweep runs it: no supervisor, so no heartbeat; the
        # environment is the controller: no swing-up, catch or fall-back
        free = replace(cfg, {"safety.heartbeat_timeout_s": 0.0}, "a free run")
        self.spec = ffi.new("fr_venv_spec *")
        s = self.spec
        s.loop = params.loop_params(free)[0]
        s.safety = params.safety_params(free)[0]
        s.plant = hw_plant.plant_params(free)[0]
        s.loop.su.start = lib.FR_SU_OFF
        s.loop.su.fall_back_q2_rad = 0.0
        if base_controller is None:
            s.loop.ctrl.kind = lib.FR_CTRL_NONE
        if not q2_limit:
            s.safety.q2_limit_rad = 0.0
        s.torque_gain = 1.0
        self.tau_max_nm = float(cfg.safety.tau_max_nm)
        s.action_scale_nm = self.tau_max_nm  # the action: torque / safety.tau_max_nm
        s.episode_s = episode_s
        s.reward_w = list(reward_w)

    def fill(self, out: Any, plant: Plant) -> None:
        """Write ``plant`` into ``out`` (an ``fr_venv_spec`` cdata)."""
        out[0] = self.spec[0]
        out.plant.model.theta = list(plant.theta)
        out.plant.model.beta = plant.beta
        out.plant.counts_per_rev = plant.counts_per_rev
        out.plant.x0 = list(plant.x0)
        out.delay_ticks = plant.delay_ticks
        out.torque_gain = plant.torque_gain
        out.torque_offset_nm = plant.torque_offset_nm
