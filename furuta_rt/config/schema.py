"""The YAML configuration: schema, typed defaults, and validation that names
the key path, the value and what is allowed.

Precedence (as black and pip-tools do it): a ``--set KEY.PATH=VALUE`` on the
command line beats the config file, which beats the defaults below.

This module imports nothing else of furuta_rt.  Units are in the key names
(``_rad``, ``_s``, ``_nm``, ``_hz``) or, for the model parameters, in
:data:`THETA_UNITS`.
"""

from __future__ import annotations

import copy
import difflib
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Union

from furuta_rt import controllers
from furuta_rt.config.field import ConfigError, DocumentError, Field
from furuta_rt.config.frozen import build
from furuta_rt.config.link_schema import LINK
from furuta_rt.config.section import plain
from furuta_rt.config.types import Config
from furuta_rt.config.yamlio import MAX_BYTES, YamlError, brief, decode, load_yaml

__all__ = [
    "ConfigError",
    "DocumentError",
    "Field",
    "SCHEMA",
    "THETA_PAPER",
    "THETA_UNITS",
    "defaults",
    "load_config",
    "load_config_text",
    "apply_override",
    "blame",
    "override_paths",
    "parse_document",
    "read_text",
    "validate",
    "get_path",
]

#: Table I of the paper: theta1..theta9.
THETA_PAPER = (0.0619, 0.0149, 0.0185, 0.0131, 0.5076, 0.0083, 0.0007, 0.0188, 0.0087)
#: the units of theta1..theta9 (docs/conventions.md).
THETA_UNITS = ("kg·m²",) * 4 + ("N·m",) + ("N·m·s/rad",) * 2 + ("N·m",) * 2
#: the largest theta1..theta9 accepted: a bench-top rig's are 0.001-0.5 (Table I)
THETA_MAX = (10.0,) * 4 + (100.0,) + (10.0,) * 4


F = Field

#: keys renamed in the one-vocabulary change (docs/changelog.md): an old key
#: is an error that names the new one, never silently taken
RENAMED = {"loop.clock": "loop.pacing", "backend.simulated.clock": "backend.simulated.time_base"}
Schema = Dict[str, Any]  # nested dict of dicts and Fields

# The table below is laid out by hand, one key a line or two, for reading:
# the formatter leaves it alone.
# fmt: off
SCHEMA: Schema = {
    "model": {
        # the model used by the controllers, and by the simulated plant
        **{
            f"theta{i + 1}": F("float", THETA_PAPER[i], f"theta{i + 1} of Table I, {THETA_UNITS[i]}", gt=0,
                                   le=THETA_MAX[i])
            for i in range(9)
        },
        "beta": F("float", 100.0, "slope of the smooth Coulomb term tanh(beta·dq), s/rad", gt=0,
                  le=1e5),
    },
    "controller": {
        "kind": F("str", "fl", "the control law", choices=tuple(controllers.REGISTRY)),
        **{k.name: {key: F(spec.kind, spec.default, spec.doc, **spec.bounds)
                    for key, spec in k.keys.items()}
           for k in controllers.REGISTRY.values() if k.keys},
    },
    "velocity": {
        "method": F("str", "difference", "eq. (60) backward difference, or it low-pass filtered, "
                    "or a steady-state Kalman filter per joint (docs/velocity.md)",
                    choices=("difference", "filtered", "kalman")),
        "cutoff_hz": F("float", 50.0, "cutoff of the filtered derivative, Hz (below half the loop "
                       "rate)", gt=0, le=5000),
        "kalman": {
            "process_noise": F("floats", [100.0, 100.0], "[arm, pendulum] spectral density of "
                               "the white jerk of the constant-acceleration model "
                               "(model: acceleration), rad²/s⁵",
                               length=2, ge=1e-6, le=1e12),
            "position": F("str", "measured", "the position the controllers use: the measured "
                          "one, or the Kalman filter's", choices=("measured", "filtered")),
            "model": F("str", "plant", "the prediction: the plant's f_z + g_z·tau (the "
                       "controller's model), or a constant acceleration per joint",
                       choices=("plant", "acceleration")),
            "plant_process_noise": F("floats", [1e-4, 1e-4], "[arm, pendulum] spectral density "
                                     "of the white acceleration the plant model misses "
                                     "(model: plant), rad²/s³", length=2, ge=1e-9, le=1e12),
        },
    },
    "reference": {
        "shape": F("str", "sine", "q_d1 shape ('multisine': the tones of reference.multisine)",
                   choices=("sine", "constant", "multisine")),
        "amplitude_rad": F("float", 1.0, "A of q_d1 = A sin(ωt), rad (|offset_rad| + A inside "
                           "safety.q1_limit_rad)", ge=0, le=100),
        "omega_rad_s": F("float", 1.0, "ω of q_d1, rad/s (A·ω inside safety.dq1_limit_rad_s)",
                         ge=0, le=1000),
        "offset_rad": F("float", 0.0, "constant added to q_d1, rad", ge=-100, le=100),
        "ramp_s": F("float", 0.0, "reference blended in over this time (0 = off): at engagement "
                    "from the measured arm angle, at a runtime change from the old reference, s",
                    ge=0, le=3600),
        # q_d1 = offset + sum_k a_k sin(2 pi f_k t + phi_k), up to 16 tones
        "multisine": {
            "amplitudes_rad": F("floats", [], "a_k of each tone, rad", ge=0, le=100),
            "frequencies_hz": F("floats", [], "f_k of each tone, Hz", ge=0, le=500),
            "phases_rad": F("floats", [], "phi_k of each tone, rad", ge=-100, le=100),
        },
    },
    "plant": {
        "substeps": F("int", 10, "RK4 substeps per control period", ge=1, le=10000),
        "counts_per_rev": F("int", 4000, "encoder counts per revolution (0 = exact)", ge=0,
                            le=1 << 24),
        "tau_max_nm": F("float", 10.0, "amplifier saturation of the simulated rig, N·m", gt=0,
                          le=1000),
        # the simulated rig's own model (a plant that differs from the controllers'
        # model): null = the same as model.<key>
        "model": {
            **{
                f"theta{i + 1}": F("float", None, f"the simulated plant's theta{i + 1}, "
                                   f"{THETA_UNITS[i]} (null = model.theta{i + 1})", gt=0,
                                   le=100, nullable=True)
                for i in range(9)
            },
            "beta": F("float", None, "the simulated plant's beta, s/rad (null = model.beta)",
                      gt=0, le=1e6, nullable=True),
        },
        "initial_state": {
            "q1_rad": F("float", 0.0, "arm angle at t = 0, rad", ge=-100, le=100),
            "q2_rad": F("float", 0.0, "pendulum angle from upright at t = 0, rad (the tick "
                        "wraps it into (-pi, pi])", ge=-2 * math.pi, le=2 * math.pi),
            "dq1_rad_s": F("float", 0.0, "arm speed at t = 0, rad/s", ge=-1000, le=1000),
            "dq2_rad_s": F("float", 0.0, "pendulum speed at t = 0, rad/s", ge=-1000, le=1000),
        },
        # a push on the simulated pendulum after the first catch (arming.mode: swing_up;
        # docs/swing-up.md): how the fall-back re-catch is tried
        "push": {
            "after_catch_s": F("float", 1.0, "the push starts this long after the first "
                               "catch, s", ge=0, le=86400),
            "tau_nm": F("float", 0.0, "torque on the pendulum while it lasts, N·m", ge=-10,
                        le=10),
            "duration_s": F("float", 0.0, "how long it lasts (0 = no push), s", ge=0, le=10),
        },
    },
    "loop": {
        "period_s": F("float", 0.001, "control period T, s", ge=1e-4, le=0.1),
        "pacing": F("str", "realtime", "how ticks are paced: by the SCHED_FIFO thread, or "
                    "flat out in one call (as `run --free-run`)", choices=("realtime", "free_run")),
        "priority": F("int", 80, "SCHED_FIFO priority of the loop thread", ge=1, le=99),
        "cpu": F("int", -1, "CPU to pin the loop thread to (-1 = any); while it runs "
                 "the process's other, non-real-time threads are kept off it", ge=-1,
                 le=4095),
        "stack_kib": F("int", 256, "loop thread stack, KiB (prefaulted)", ge=64, le=65536),
        "require_realtime": F("bool", True, "refuse to run without SCHED_FIFO and mlockall"),
        "hold_dma_latency": F("bool", True, "hold /dev/cpu_dma_latency at 0 while running"),
        "ring_capacity": F("int", 65536, "log ring records (a power of two)", ge=2, le=1 << 24),
    },
    "safety": {
        "q1_limit_rad": F("float", 6.0, "|q1| beyond this trips (0 = off), rad", ge=0, le=100),
        "q2_limit_rad": F("float", 0.5, "|q2| beyond this trips, rad; below the controller's singularity", gt=0,
                          le=math.pi),
        "dq1_limit_rad_s": F("float", 50.0, "|dq1 estimate| beyond this trips (0 = off), rad/s", ge=0,
                             le=1000),
        "dq2_limit_rad_s": F("float", 50.0, "|dq2 estimate| beyond this trips (0 = off), rad/s", ge=0,
                             le=1000),
        "jump_limit_rad": F("float", 0.5, "encoder step per tick beyond this trips (0 = off), rad", ge=0,
                            le=2 * math.pi),
        "tau_max_nm": F("float", 10.0, "torque clamp, N·m", gt=0, le=100),
        "max_consecutive_overruns": F("int", 50, "this many periods missed in a row trip (0 = off)",
                                      ge=0, le=1_000_000),
        "heartbeat_timeout_s": F("float", 0.5, "supervisor heartbeat missing this long trips (0 = off), s",
                                 ge=0, le=60),
        "encoder_stale_s": F("float", 0.0, "an encoder reading unchanged this long while armed "
                             "trips (a stuck counter; 0 = off, as for regulation at a constant "
                             "reference), s", ge=0, le=60),
        "on_q2_limit": F("str", "trip", "once caught, |q2| beyond the limit trips ('trip'), or "
                         "swings the pendulum up again ('swing_up', beyond "
                         "swing_up.fall_back_q2_rad)", choices=("trip", "swing_up")),
        "encoder_stuck_rad": F("float", 0.15, "a joint's counter holding still while the model, "
                               "under the applied torque, predicts it moved this far trips "
                               "(encoder_stuck; 0 = off), rad", ge=0, le=10),
    },
    "experiment": {
        "duration_s": F("float", 15.0, "length of the run (its records are kept in memory: "
                        "about 9 MB per minute at 1 kHz), s", gt=0, le=86400),
        "window_s": F("floats", [8.71, 15.0], "[t1, t2] of the indexes, s", length=2, ge=0,
                      le=86400),
    },
    "arming": {
        "catch_q2_rad": F("float", 0.05, "arming needs |q2| within this, rad", gt=0, le=math.pi),
        "catch_speed_rad_s": F("float", 0.5, "and both joint speed estimates within this, rad/s", gt=0,
                                   le=1000),
        "catch_hold_s": F("float", 0.2, "held for this long, s", ge=0, le=60),
        "timeout_s": F("float", 0.0, "give up an arm request after this (0 = wait), s", ge=0,
                       le=86400),
        "mode": F("str", "catch", "'catch': control engages once the pendulum is held in the "
                  "catch window (lifted by hand); 'swing_up': arming swings it up from "
                  "hanging and the loop switches to the controller at the catch",
                  choices=("catch", "swing_up")),
    },
    # swing-up by energy control (docs/swing-up.md); used by arming.mode: swing_up,
    # safety.on_q2_limit: swing_up and swing_up.let_down
    "swing_up": {
        "k_energy": F("float", None, "k_E: arm acceleration per joule of energy error, the "
                      "swing-up's torque k_E theta1 (null: accel_max_rad_s2 / (0.015 · 2 theta5), "
                      "from the model), (rad/s²)/J", gt=0, le=1e5, nullable=True),
        "accel_max_rad_s2": F("float", 15.0, "saturation of the energy term (the swing-up's "
                              "torque theta1 × this), rad/s²", gt=0, le=1000),
        "kp_arm": F("float", 10.0, "arm centring (the swing-up's torque M11 q1 × this), 1/s²",
                    ge=0, le=1e4),
        "kd_arm": F("float", 3.0, "arm damping (the swing-up's on the arm's momentum, × 1 + "
                    "2 cos² q2 above horizontal), 1/s", ge=0, le=1e3),
        "travel_rad": F("float", math.pi, "|q1| the arm stays within while swinging, rad", gt=0, le=100),
        "tau_max_nm": F("float", 2.0, "the swing-up's own torque limit, N·m", gt=0, le=100),
        "kick_speed_rad_s": F("float", 0.3, "a pendulum slower than this ...", ge=0, le=100),
        "kick_energy_j": F("float", 0.02, "... with less energy than hanging + this is kicked "
                           "(the energy term's limit) to start, J", ge=0, le=10),
        "energy_top_q2_rad": F("float", 0.0, "the energy term uses the model's E itself within "
                               "this |q2| (0: never; the estimate of docs/swing-up.md "
                               "elsewhere), rad", ge=0, le=3.2),
        "target_energy_j": F("float", 0.0025, "the swing-up pumps E towards this (a little above "
                             "upright at rest, so the pendulum arrives with a little speed), J",
                             ge=0, le=10),
        "catch_q2_rad": F("float", None, "caught: |q2| within this (null: 0.6 × the fall-back "
                          "bound, at most 0.35) ..., rad", gt=0, le=3.2, nullable=True),
        "catch_energy_j": F("float", 0.03, "... and |Er|, the reduced energy the swing-up "
                            "pumps (0 upright at rest), within this, J", gt=0, le=10),
        "catch_ramp_s": F("float", 2.0, "at the catch the reference is blended in from the "
                          "arm's position over this (0 = a step), s", ge=0, le=3600),
        "fall_back_q2_rad": F("float", None, "with safety.on_q2_limit: swing_up, |q2| beyond "
                              "this swings up again (null = safety.q2_limit_rad), rad", gt=0,
                              nullable=True, le=3.2),
        "timeout_s": F("float", 30.0, "a swing-up not caught after this is given up (zero "
                       "torque, disarmed), s", gt=0, le=3600),
        "let_down": F("bool", False, "at the end of an experiment (duration or disarm) remove "
                      "the energy until the pendulum hangs still, then zero torque"),
        "let_down_damping": F("float", 5.0, "let down: arm acceleration per rad/s of "
                              "dq2·cos q2 on top of the energy term (damping), 1/s", ge=0, le=1e3),
        "let_down_k_energy": F("float", 50.0, "let down: k_E, (rad/s²)/J", ge=0, le=1e5),
        "let_down_kp_arm": F("float", 3.0, "let down: arm centring, 1/s²", ge=0, le=1e4),
        "let_down_kd_arm": F("float", 5.0, "let down: arm damping, 1/s", ge=0, le=1e3),
        "rest_energy_j": F("float", 0.005, "let down: E within this of hanging ..., J", gt=0, le=10),
        "rest_speed_rad_s": F("float", 0.2, "... and both speeds below this, rad/s", gt=0, le=100),
        "let_down_timeout_s": F("float", 15.0, "the let-down gives up (zero torque) after "
                                "this, s", gt=0, le=600),
    },
    "backend": {
        "kind": F("str", "sim", "the I/O: the simulated plant, the Sensoray 626, or a "
                  "microcontroller board over a serial link", choices=("sim", "s626", "link")),
        "link": LINK,
        # the Sensoray 626 through comedi; null = must be measured on the rig
        "s626": {
            "device": F("str", "/dev/comedi0", "the comedi device node"),
            "library": F("str", "libcomedi.so.0", "comedilib to dlopen, a path, or 'simulated' "
                         "for the simulated board built with the package"),
            "ao_subdevice": F("int", 1, "the analog output subdevice", ge=0, le=255),
            "ao_channel": F("int", 0, "the DAC channel driving the amplifier", ge=0, le=3),
            "counter_subdevice": F("int", 5, "the counter subdevice", ge=0, le=255),
            "encoder_channels": F("ints", [0, 1], "[arm, pendulum] counter channels (0 = 0A, 1 = 1A)",
                                  length=2, ge=0, le=5),
            "encoder_signs": F("ints", None, "[arm, pendulum] +1 or -1 so that q follows Fig. 1",
                               length=2, ge=-1, le=1, nullable=True),
            "counts_per_rev": F("floats", None, "[arm, pendulum] counts per revolution as decoded "
                                "(stock s626 driver: 1x, 1000 for a 1000-line encoder)", length=2,
                                gt=0, le=1 << 24, nullable=True),
            "pendulum_at_start": F("str", None, "where the pendulum is when the backend opens: "
                                   "'hanging' (q2 = pi) or 'upright' (q2 = 0)",
                                   choices=("hanging", "upright"), nullable=True),
            "amp_gain_a_per_v": F("float", None, "servo amplifier gain in current mode, A/V",
                                  gt=0, le=100, nullable=True),
            "motor_kt_nm_per_a": F("float", None, "motor torque constant, N·m/A", gt=0, le=100,
                                   nullable=True),
            "tau_max_nm": F("float", None, "the amplifier and motor limit as torque, N·m "
                            "(saturation before the DAC code)", gt=0, le=100, nullable=True),
            "preload": F("int", 0x800000, "counter preload", ge=0, le=0xFFFFFF),
            "io": F("str", "combined", "'combined': one insnlist per tick (DAC and encoders at "
                    "the end of the tick); 'split': encoders at its start, DAC at its end",
                    choices=("combined", "split")),
            "torque_sign": F("int", None, "+1, or -1 when the motor turns against the DAC's "
                             "sign (wired backwards); `furuta-rt hw calibrate` measures it "
                             "(null: +1, with a warning)", ge=-1, le=1, nullable=True),
            # a DIO bit toggled every tick; the amplifier's enable circuit
            # needs the toggling (docs/safety.md)
            "charge_pump": {
                "enabled": F("bool", False, "toggle a digital output in every tick's write list "
                             "(wire it to the amplifier's enable through a charge pump)"),
                "subdevice": F("int", 2, "its DIO subdevice (s626: 2, 3 or 4)", ge=0, le=255),
                "channel": F("int", 0, "its channel", ge=0, le=15),
            },
        },
        # the simulated board (backend.s626.library: simulated)
        "simulated": {
            "start": F("str", "hanging", "where the simulated pendulum starts",
                       choices=("hanging", "upright")),
            "reset": F("bool", True, "re-create the board (DAC at 0 V, pendulum at start) when "
                       "`run` or `daemon` starts; safe-off and hw probe never do"),
            "time_base": F("str", "wall", "'wall': the board's pendulum moves with the "
                           "wall clock; 'ticks': one loop period per encoder read, deterministic "
                           "(free-run and stepped work)", choices=("wall", "ticks")),
            # how the simulated board is really wired, whatever backend.s626 believes
            # (to test calibration): all off = encoders count with q1, q2 of Fig. 1, the
            # motor turns q1 positive for a positive voltage, the gain as configured
            "counts_per_rev": F("int", None, "the simulated encoders' true counts per "
                                "revolution (null = backend.s626.counts_per_rev)", ge=1,
                                le=1 << 24, nullable=True),
            "arm_encoder_reversed": F("bool", False, "the arm encoder counts down as q1 "
                                      "grows (the rig needs encoder_signs[0] = -1)"),
            "pendulum_encoder_reversed": F("bool", False, "the pendulum encoder counts down as "
                                           "q2 grows (the rig needs encoder_signs[1] = -1)"),
            "motor_reversed": F("bool", False, "the motor is wired backwards (a positive DAC "
                                "voltage turns the arm clockwise)"),
            "amp_gain_factor": F("float", 1.0, "the simulated amplifier's true gain over "
                                 "backend.s626.amp_gain_a_per_v", gt=0, le=100),
            "amp_enable_drop_s": F("float", 0.02, "with backend.s626.charge_pump.enabled: the "
                                   "simulated amplifier is disabled (no torque) this long after "
                                   "the pump stops toggling, s", gt=0, le=60),
        },
    },
    # `furuta-rt identify`: the excitation and the fit (docs/commissioning.md);
    # the defaults stay inside configs/rig/s626.yaml's limits
    "identify": {
        "duration_s": F("float", 20.0, "length of each excitation run, s", gt=2, le=600),
        "arm_amplitude_rad": F("float", 0.8, "peak |q_d1 - offset| of the multisine, rad", gt=0, le=10),
        "tones": F("int", 10, "multisine tones (Schroeder phases), log-spaced", ge=2, le=15),
        "f_min_hz": F("float", 0.2, "lowest tone, Hz", gt=0, le=500),
        "f_max_hz": F("float", 3.2, "highest tone, Hz", gt=0, le=500),
        "reversal_hz": F("float", 0.05, "a slow arm sweep on top (slow reversals for the "
                         "Coulomb terms; 0 = none), Hz", ge=0, le=100),
        "reversal_amplitude_rad": F("float", 0.5, "its amplitude, rad", ge=0, le=10),
        "ramp_s": F("float", 1.0, "the excitation blended in over this time, s", ge=0, le=3600),
        "kp_nm_per_rad": F("float", 1.2, "arm PD gain of the excitation, N·m/rad", gt=0, le=100),
        "kd_nm_s_per_rad": F("float", 0.05, "arm PD damping of the excitation, N·m·s/rad", ge=0, le=10),
        "smooth_hz": F("float", 10.0, "zero-phase low-pass of the positions before the "
                       "velocities are taken, Hz", gt=0, le=500),
        "filter_lambda_1_s": F("float", 15.0, "lambda of the regression filter "
                               "lambda/(s + lambda), 1/s", gt=0, le=1e4),
        "drop_s": F("float", 1.0, "seconds dropped at each end of a run (filter transients), s",
                    ge=0, le=600),
        "max_cond": F("float", 1000.0, "a fit whose column-scaled regressor has a larger "
                      "condition number is refused", gt=1, le=1e12),
        "poor_rel_std": F("float", 0.1, "a theta whose standard error exceeds this fraction "
                          "of its value is flagged as poorly determined", gt=0, le=100),
    },
    # `furuta-rt hw calibrate`: the torque pulse that finds the torque sign
    "calibrate": {
        "pulse_fraction": F("float", 0.2, "the pulse as a fraction of the backend's torque "
                            "limit (backend.s626.tau_max_nm; the link: the board's clamp)",
                            gt=0, le=0.5),
        "pulse_s": F("float", 0.1, "how long the pulse lasts, s", gt=0, le=1),
        "observe_s": F("float", 0.2, "how long the arm's answer is watched after it, s",
                       ge=0, le=5),
        "max_travel_rad": F("float", 0.5, "the pulse is cut as soon as the arm moved this "
                            "far, rad", gt=0, le=3.2),
    },
    "log": {
        "dir": F("path", None, "run log directory ($LOGS_DIRECTORY overrides; "
                 "default ~/.local/state/furuta-rt/runs)", nullable=True),
        "flush_interval_s": F("float", 0.1, "records are written to the file this often, s",
                              gt=0, le=5),
    },
    "daemon": {
        "runtime_dir": F("path", None, "socket and shared memory ($RUNTIME_DIRECTORY overrides; "
                         "default $XDG_RUNTIME_DIR/furuta-rt or /tmp/furuta-rt-UID)", nullable=True),
        "allow_users": F("strs", [], "user names or uids allowed on the control socket "
                         "(besides root and the daemon's own user)"),
        "allow_groups": F("strs", [], "group names or gids allowed on the control socket"),
        "supervise_period_s": F("float", 0.01, "the supervisor's cycle, s", gt=0, le=0.1),
        "disarm_after_s": F("float", 0.0, "daemon: disarm this long after engaging "
                            "(0 = run until disarmed), s", ge=0, le=86400),
        "user": F("str", None, "the user the daemon runs as (a name or uid, e.g. furuta-rt "
                  "under systemd): clients trust a control socket owned by it, root or "
                  "themselves only", nullable=True),
    },
}
# fmt: on


def _is_section(node: Any) -> bool:
    return isinstance(node, dict)


def defaults(schema: Schema = SCHEMA) -> Dict[str, Any]:
    """The full default configuration."""
    out: Dict[str, Any] = {}
    for key, node in schema.items():
        out[key] = defaults(node) if _is_section(node) else copy.deepcopy(node.default)
    return out


def _suggest(key: str, options: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, list(options), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _known_keys(schema: Schema) -> str:
    return "keys " + ", ".join(sorted(schema))


def validate(
    raw: Any,
    schema: Schema = SCHEMA,
    path: str = "",
    source: str = "",
    errors: Optional[List[ConfigError]] = None,
) -> Dict[str, Any]:
    """Check a raw mapping against the schema and fill in the defaults.

    Raises the first ConfigError, or, when ``errors`` is a list, appends
    every error to it and uses the default for each bad value."""

    def fail(e: ConfigError) -> None:
        if errors is None:
            raise e
        errors.append(e)

    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        fail(ConfigError(path, raw, "a mapping with " + _known_keys(schema), source))
        raw = {}
    out: Dict[str, Any] = {}
    for key in raw:
        if not isinstance(key, str) or key not in schema:
            sub = f"{path}.{key}" if path else str(key)
            hint = (
                f" ({sub} was renamed to {RENAMED[sub]}: see docs/changelog.md)"
                if sub in RENAMED
                else _suggest(str(key), list(schema))
            )
            fail(ConfigError(sub, raw[key], "a known key: " + _known_keys(schema) + hint, source))
    for key, node in schema.items():
        sub = f"{path}.{key}" if path else key
        if _is_section(node):
            out[key] = validate(raw.get(key), node, sub, source, errors)
        elif key in raw:
            try:
                out[key] = node.coerce(sub, raw[key], source)
            except ConfigError as e:
                fail(e)
                out[key] = copy.deepcopy(node.default)
        else:
            out[key] = copy.deepcopy(node.default)
    return out


def schema_node(dotted: str, schema: Schema = SCHEMA) -> Any:
    """The schema node at a dotted path, or a ConfigError naming it."""
    node: Any = schema
    done: List[str] = []
    for part in dotted.split("."):
        if not _is_section(node) or part not in node:
            where = ".".join(done) or "(top level)"
            options = list(node) if _is_section(node) else []
            raise ConfigError(
                dotted,
                part,
                f"an existing key path; under {where} there are "
                + (", ".join(sorted(options)) if options else "no keys")
                + _suggest(part, options),
            )
        node = node[part]
        done.append(part)
    return node


def apply_override(
    raw: Dict[str, Any], assignment: str, schema: Schema = SCHEMA, source: str = "--set"
) -> str:
    """Apply one ``KEY.PATH=VALUE`` (the value is read as YAML, bounded as a
    file is) to a raw config; returns the key path.  Its errors say they come
    from ``source`` (``--set``, or ``set`` over the control socket)."""
    if "=" not in assignment:
        raise ConfigError(source, brief(assignment), "KEY.PATH=VALUE, e.g. controller.fl.kp=3")
    dotted, _, text = assignment.partition("=")
    dotted = dotted.strip()
    try:
        node = schema_node(dotted, schema)
    except ConfigError as e:
        raise e.from_source(source) from None
    if _is_section(node):
        raise ConfigError(
            dotted,
            text,
            "a value, not a section: use one of "
            + ", ".join(f"{dotted}.{k}" for k in sorted(node)),
            source,
        )
    try:
        value = load_yaml(text) if text.strip() else None
    except YamlError as e:
        raise ConfigError(dotted, text, f"a YAML value ({e.what})", source) from None
    target = raw
    parts = dotted.split(".")
    for part in parts[:-1]:
        nxt = target.get(part)
        if not isinstance(nxt, dict):
            nxt = {}
            target[part] = nxt
        target = nxt
    target[parts[-1]] = value
    return dotted


def override_paths(overrides: Sequence[str]) -> List[str]:
    """The key paths that ``--set`` assignments name."""
    return [a.partition("=")[0].strip() for a in overrides if "=" in a]


def blame(e: ConfigError, paths: Sequence[str], source: str = "--set") -> ConfigError:
    """The error said to come from ``--set`` when its key was set there."""
    if e.source.startswith(source):
        return e
    for p in paths:
        if e.path == p or e.path.startswith(p + ".") or p.startswith(e.path + "."):
            return e.from_source(source)
    return e


def parse_document(text: str, source: str = "<string>") -> Any:
    """The raw YAML of a config (bounded, YAML 1.2, no duplicate keys), or a
    DocumentError with the line, the column and the parser's description."""
    try:
        return load_yaml(text)
    except YamlError as e:
        raise DocumentError(str(e), source, e.path) from None


def load_config_text(text: str, overrides: Sequence[str] = (), source: str = "<string>") -> Config:
    raw = parse_document(text, source)
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError("", raw, "a YAML mapping at the top level", source)
    paths = [apply_override(raw, ov) for ov in overrides]
    try:
        return build(validate(raw, source=source))
    except ConfigError as e:
        raise blame(e, paths) from None


def read_text(path: Union[str, Path]) -> str:
    """A config file's text: readable, at most yamlio.MAX_BYTES, UTF-8; else a
    ConfigError (``--config``) or a DocumentError saying why."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as e:
        raise ConfigError("--config", str(p), f"a readable YAML file ({e.strerror})") from None
    try:
        return decode(data)
    except YamlError as e:
        raise DocumentError(str(e), str(p)) from None


def load_config(path: Union[str, Path], overrides: Sequence[str] = ()) -> Config:
    """Read, override and validate a YAML config file."""
    return load_config_text(read_text(path), overrides, source=str(path))


def get_path(cfg: Any, dotted: str) -> Any:
    """The value at a dotted key path of a Config (or of a checked mapping)."""
    node: Any = cfg
    for part in dotted.split("."):
        node = node[part] if isinstance(node, dict) else getattr(node, part)
    return plain(node)
