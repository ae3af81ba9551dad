"""A validated config turned into the C core's parameter structs.

The one place that knows both the YAML names and the C struct fields.
"""

from __future__ import annotations

import math
from typing import Any, List, Tuple

from furuta_rt import config, controllers, kalman
from furuta_rt.config.types import Config
from furuta_rt.core import ffi, lib
from furuta_rt.hw import plant
from furuta_rt.params import swingup_gains

VEL_METHOD = {
    "difference": lib.FR_VEL_DIFFERENCE,
    "filtered": lib.FR_VEL_FILTERED,
    "kalman": lib.FR_VEL_KALMAN,
}
KALMAN_POSITION = {"measured": lib.FR_KPOS_MEASURED, "filtered": lib.FR_KPOS_FILTERED}
KALMAN_MODEL = {"acceleration": lib.FR_KMODEL_ACCELERATION, "plant": lib.FR_KMODEL_PLANT}
REF_SHAPE = {
    "sine": lib.FR_REF_SINE,
    "constant": lib.FR_REF_CONSTANT,
    "multisine": lib.FR_REF_MULTISINE,
}


def theta(cfg: Config) -> List[float]:
    """theta1..theta9 of the controllers' model (model.*)."""
    return [float(t) for t in config.model_theta(cfg)]


def fill_model(p: Any, cfg: Config) -> None:
    p.theta = theta(cfg)
    p.beta = cfg.model.beta


def hanging(cfg: Config) -> bool:
    """The configured controller runs with the pendulum hanging (no q2 limit,
    catch window around q2 = pi): lib.fr_ctrl_hanging."""
    return bool(lib.fr_ctrl_hanging(controllers.get(cfg.controller.kind).c_kind))


def swing_up_params(cfg: Config, su: Any) -> None:
    """Fill fr_swingup_params from swing_up, arming.mode and safety.on_q2_limit."""
    s = cfg.swing_up
    period = cfg.loop.period_s
    su.start = lib.FR_SU_START if cfg.arming.mode == "swing_up" else lib.FR_SU_OFF
    su.let_down = 1 if s.let_down else 0
    su.k_energy = swingup_gains.k_energy(cfg)
    su.accel_max_rad_s2 = s.accel_max_rad_s2
    su.kp_arm, su.kd_arm = s.kp_arm, s.kd_arm
    su.travel_rad = s.travel_rad
    su.tau_max_nm = s.tau_max_nm
    su.kick_speed_rad_s, su.kick_energy_j = s.kick_speed_rad_s, s.kick_energy_j
    su.energy_top_q2_rad = s.energy_top_q2_rad
    su.target_energy_j = s.target_energy_j
    su.catch_q2_rad, su.catch_energy_j = swingup_gains.catch_q2(cfg), s.catch_energy_j
    su.catch_ramp_s = s.catch_ramp_s
    su.fall_back_q2_rad = fall_back_q2(cfg) if cfg.safety.on_q2_limit == "swing_up" else 0.0
    su.let_down_damping = s.let_down_damping
    su.let_down_k_energy = s.let_down_k_energy
    su.let_down_kp_arm, su.let_down_kd_arm = s.let_down_kp_arm, s.let_down_kd_arm
    su.rest_energy_j, su.rest_speed_rad_s = s.rest_energy_j, s.rest_speed_rad_s
    su.let_down_ticks = int(math.ceil(s.let_down_timeout_s / period))


def arming_params(cfg: Config, a: Any) -> None:
    """Fill fr_arming_params (the hand-lifted catch's window, decided in the
    tick: csrc/catch.c) from arming.*; the hold and the timeout in ticks."""
    arming, period = cfg.arming, cfg.loop.period_s
    a.catch_q2_rad, a.catch_speed_rad_s = arming.catch_q2_rad, arming.catch_speed_rad_s
    a.hold_ticks = catch_hold_ticks(cfg)
    a.timeout_ticks = int(math.ceil(arming.timeout_s / period - 1e-9))


def catch_hold_ticks(cfg: Config) -> int:
    """arming.catch_hold_s in ticks in a row inside the window (at least 1)."""
    return max(1, int(round(cfg.arming.catch_hold_s / cfg.loop.period_s)))


def fall_back_q2(cfg: Config) -> float:
    """swing_up.fall_back_q2_rad, null meaning safety.q2_limit_rad."""
    fb = cfg.swing_up.fall_back_q2_rad
    return float(cfg.safety.q2_limit_rad if fb is None else fb)


def loop_params(cfg: Config) -> Any:
    lp = ffi.new("fr_loop_params *")
    lp.period_s = cfg.loop.period_s
    fill_model(lp.model, cfg)
    m = controllers.Model(tuple(theta(cfg)), float(cfg.model.beta), lp.period_s, cfg.reference)
    controllers.fill(lp.ctrl, cfg, m)
    lp.vel.method = VEL_METHOD[cfg.velocity.method]
    lp.vel.cutoff_hz = cfg.velocity.cutoff_hz
    if cfg.velocity.method == "kalman":  # the gain from the encoders' resolution
        lp.vel.kalman_gain = kalman.gains(cfg)
    lp.vel.kalman_position = KALMAN_POSITION[cfg.velocity.kalman.position]
    lp.vel.kalman_model = KALMAN_MODEL[cfg.velocity.kalman.model]
    r = cfg.reference
    lp.ref.shape = REF_SHAPE[r.shape]
    lp.ref.amplitude_rad = r.amplitude_rad
    lp.ref.omega_rad_s = r.omega_rad_s
    lp.ref.offset_rad = r.offset_rad
    lp.ramp_s = r.ramp_s
    ms = r.multisine
    if r.shape == "multisine":
        n = len(ms.amplitudes_rad)
        lp.ref.n_tones = n
        lp.ref.tone_amp_rad[0:n] = ms.amplitudes_rad
        lp.ref.tone_omega_rad_s[0:n] = [2 * math.pi * f for f in ms.frequencies_hz]
        lp.ref.tone_phase_rad[0:n] = ms.phases_rad
    swing_up_params(cfg, lp.su)
    arming_params(cfg, lp.arming)
    return lp


def safety_params(cfg: Config) -> Any:
    s = cfg.safety
    sp = ffi.new("fr_safety_params *")
    sp.q1_limit_rad = s.q1_limit_rad
    sp.q2_limit_rad = s.q2_limit_rad
    sp.dq1_limit_rad_s = s.dq1_limit_rad_s
    sp.dq2_limit_rad_s = s.dq2_limit_rad_s
    sp.jump_limit_rad = s.jump_limit_rad
    sp.tau_max_nm = s.tau_max_nm
    sp.max_consecutive_overruns = s.max_consecutive_overruns
    period = cfg.loop.period_s
    sp.heartbeat_timeout_ticks = int(math.ceil(s.heartbeat_timeout_s / period))
    sp.stale_timeout_ticks = int(math.ceil(s.encoder_stale_s / period))
    sp.stuck_limit_rad = s.encoder_stuck_rad
    return sp


def n_ticks(cfg: Config) -> int:
    """Ticks k = 0..N for a run of duration_s: N + 1 records."""
    return int(round(cfg.experiment.duration_s / cfg.loop.period_s)) + 1


def batch_exp(e: Any, cfg: Config) -> None:
    """Fill one fr_batch_exp (csrc/batch.c) from a validated config: the
    experiment `run --free-run` runs (heartbeat off, as experiment.free_run)."""
    free = config.replace(cfg, {"safety.heartbeat_timeout_s": 0.0}, "a free run")
    e.loop = loop_params(free)[0]
    e.safety = safety_params(free)[0]
    e.plant = plant.plant_params(free)[0]
    e.n_ticks = n_ticks(free)
    e.window_s = list(free.experiment.window_s)
    # a swing-up run as engine/swingup.free_run drives it
    period = free.loop.period_s
    su = free.swing_up
    e.su_give_up_ticks = int(round(su.timeout_s / period))
    e.su_let_down_ticks = int(round(su.let_down_timeout_s / period)) + 2
    e.push_tick, e.push_ticks, e.push_tau_nm = push_ticks(free)


def push_ticks(cfg: Config) -> Tuple[int, int, float]:
    """plant.push in ticks: (start after the first catch, length, torque on
    the pendulum, N*m); length 0: none (also outside a swing-up run, whose
    clock has no catch).  The batch (csrc/batch.c) and engine/swingup.free_run
    push on the same ticks."""
    p = cfg.plant.push
    period = cfg.loop.period_s
    n = int(round(p.duration_s / period))
    if cfg.arming.mode != "swing_up" or n == 0 or p.tau_nm == 0.0:
        return 0, 0, 0.0
    return int(round(p.after_catch_s / period)), n, float(p.tau_nm)
