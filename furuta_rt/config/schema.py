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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Union

import yaml

from furuta_rt import controllers

__all__ = [
    "ConfigError",
    "Field",
    "SCHEMA",
    "THETA_PAPER",
    "THETA_UNITS",
    "defaults",
    "load_config",
    "load_config_text",
    "apply_override",
    "validate",
    "get_path",
]

#: Table I of the paper: theta1..theta9.
THETA_PAPER = (0.0619, 0.0149, 0.0185, 0.0131, 0.5076, 0.0083, 0.0007, 0.0188, 0.0087)
#: the units of theta1..theta9 (docs/conventions.md).
THETA_UNITS = ("kg·m²",) * 4 + ("N·m",) + ("N·m·s/rad",) * 2 + ("N·m",) * 2


class ConfigError(ValueError):
    """A configuration value is not allowed.  ``path`` is the dotted key."""

    def __init__(self, path: str, value: Any, allowed: str, source: str = "") -> None:
        self.path = path
        self.value = value
        self.allowed = allowed
        self.source = source
        where = f" in {source}" if source else ""
        got = "null (not set)" if value is None else repr(value)
        super().__init__(f"{path or '(top level)'}{where}: got {got}; allowed: {allowed}")


Number = Union[int, float]


@dataclass(frozen=True)
class Field:
    """One configurable value."""

    kind: str  # "float", "int", "bool", "str", "strs", "floats", "ints", "path"
    default: Any
    doc: str = ""
    gt: Optional[float] = None  # value > gt
    ge: Optional[float] = None  # value >= ge
    le: Optional[float] = None  # value <= le
    lt: Optional[float] = None  # value < lt
    choices: Optional[Sequence[str]] = None
    length: Optional[int] = None  # for "floats"
    nullable: bool = False

    def allowed(self) -> str:
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str" and self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind in ("str", "path"):
            return "a string" + (" or null" if self.nullable else "")
        if self.kind == "strs":
            return "a list of strings or integers" + (f" ({self.doc})" if self.doc else "")
        bounds = []
        if self.gt is not None:
            bounds.append(f"> {self.gt:g}")
        if self.ge is not None:
            bounds.append(f">= {self.ge:g}")
        if self.lt is not None:
            bounds.append(f"< {self.lt:g}")
        if self.le is not None:
            bounds.append(f"<= {self.le:g}")
        what = {"float": "a finite number", "int": "an integer"}.get(self.kind, "")
        if self.kind in ("floats", "ints"):
            noun = "integers" if self.kind == "ints" else "finite numbers"
            what = f"a list of {self.length} {noun}" if self.length else f"a list of {noun}"
            if bounds:
                what += ", each"
        s = what + (" " + " and ".join(bounds) if bounds else "")
        if self.nullable:
            s += " or null"
        return s + (f" ({self.doc})" if self.doc else "")

    def coerce(self, path: str, value: Any, source: str = "") -> Any:
        def bad() -> ConfigError:
            return ConfigError(path, value, self.allowed(), source)

        if value is None:
            if self.nullable:
                return None
            raise bad()
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise bad()
            return value
        if self.kind in ("str", "path"):
            if not isinstance(value, str):
                raise bad()
            if self.choices and value not in self.choices:
                raise bad()
            return value
        if self.kind == "strs":
            if not isinstance(value, list) or not all(
                    isinstance(v, (str, int)) and not isinstance(v, bool) for v in value):
                raise bad()
            return [str(v) for v in value]
        if self.kind == "ints":
            if not isinstance(value, (list, tuple)) or (
                    self.length is not None and len(value) != self.length) or not all(
                    isinstance(v, int) and not isinstance(v, bool) for v in value):
                raise bad()
            for v in value:
                self._check_bounds(v, bad)
            return list(value)
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad()
            self._check_bounds(value, bad)
            return value
        if self.kind == "float":
            v = self._number(value, bad)
            self._check_bounds(v, bad)
            return v
        if self.kind == "floats":
            if not isinstance(value, (list, tuple)):
                raise bad()
            if self.length is not None and len(value) != self.length:
                raise bad()
            out = [self._number(v, bad) for v in value]
            for v in out:
                self._check_bounds(v, bad)
            return out
        raise AssertionError(self.kind)

    @staticmethod
    def _number(value: Any, bad: Callable[[], ConfigError]) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad()
        v = float(value)
        if not math.isfinite(v):
            raise bad()
        return v

    def _check_bounds(self, v: Number, bad: Callable[[], ConfigError]) -> None:
        if self.gt is not None and not v > self.gt:
            raise bad()
        if self.ge is not None and not v >= self.ge:
            raise bad()
        if self.lt is not None and not v < self.lt:
            raise bad()
        if self.le is not None and not v <= self.le:
            raise bad()


F = Field

#: keys renamed in the one-vocabulary change (docs/changelog.md): an old key
#: is an error that names the new one, never silently taken
RENAMED = {"loop.clock": "loop.pacing", "backend.simulated.clock": "backend.simulated.time_base"}
Schema = Dict[str, Any]  # nested dict of dicts and Fields

SCHEMA: Schema = {
    "model": {
        # the model used by the controllers, and by the simulated plant
        **{
            f"theta{i + 1}": F("float", THETA_PAPER[i], f"theta{i + 1} of Table I, {THETA_UNITS[i]}", gt=0)
            for i in range(9)
        },
        "beta": F("float", 100.0, "slope of the smooth Coulomb term tanh(beta·dq), s/rad", gt=0),
    },
    "controller": {
        "kind": F("str", "fl", "the control law", choices=tuple(controllers.REGISTRY)),
        **{k.name: {key: F(spec.kind, spec.default, spec.doc, **spec.bounds)
                    for key, spec in k.keys.items()}
           for k in controllers.REGISTRY.values() if k.keys},
    },
    "velocity": {
        "method": F("str", "difference", "eq. (60) backward difference, or it low-pass filtered",
                    choices=("difference", "filtered")),
        "cutoff_hz": F("float", 50.0, "cutoff of the filtered derivative, Hz", gt=0),
    },
    "reference": {
        "shape": F("str", "sine", "q_d1 shape", choices=("sine", "constant")),
        "amplitude_rad": F("float", 1.0, "A of q_d1 = A sin(ωt), rad", ge=0),
        "omega_rad_s": F("float", 1.0, "ω of q_d1, rad/s", ge=0),
        "offset_rad": F("float", 0.0, "constant added to q_d1, rad"),
        "ramp_s": F("float", 0.0, "reference blended in over this time (0 = off): at engagement "
                    "from the measured arm angle, at a runtime change from the old reference, s",
                    ge=0),
    },
    "plant": {
        "substeps": F("int", 10, "RK4 substeps per control period", ge=1, le=10000),
        "counts_per_rev": F("int", 4000, "encoder counts per revolution (0 = exact)", ge=0,
                            le=1 << 24),
        "tau_max_nm": F("float", 10.0, "amplifier saturation of the simulated rig, N·m", gt=0),
        "initial_state": {
            "q1_rad": F("float", 0.0, "arm angle at t = 0, rad"),
            "q2_rad": F("float", 0.0, "pendulum angle from upright at t = 0, rad"),
            "dq1_rad_s": F("float", 0.0, "arm speed at t = 0, rad/s"),
            "dq2_rad_s": F("float", 0.0, "pendulum speed at t = 0, rad/s"),
        },
    },
    "loop": {
        "period_s": F("float", 0.001, "control period T, s", ge=1e-4, le=0.1),
        "pacing": F("str", "realtime", "how ticks are paced: by the SCHED_FIFO thread, or "
                    "flat out in one call (as `run --free-run`)", choices=("realtime", "free_run")),
        "priority": F("int", 80, "SCHED_FIFO priority of the loop thread", ge=1, le=99),
        "cpu": F("int", -1, "CPU to pin the loop thread to (-1 = any)", ge=-1, le=4095),
        "stack_kib": F("int", 256, "loop thread stack, KiB (prefaulted)", ge=64, le=65536),
        "require_realtime": F("bool", True, "refuse to run without SCHED_FIFO and mlockall"),
        "hold_dma_latency": F("bool", True, "hold /dev/cpu_dma_latency at 0 while running"),
        "ring_capacity": F("int", 65536, "log ring records (a power of two)", ge=2, le=1 << 24),
    },
    "safety": {
        "q1_limit_rad": F("float", 6.0, "|q1| beyond this trips (0 = off), rad", ge=0),
        "q2_limit_rad": F("float", 0.5, "|q2| beyond this trips, rad; below the controller's singularity", gt=0),
        "dq1_limit_rad_s": F("float", 50.0, "|dq1 estimate| beyond this trips (0 = off), rad/s", ge=0),
        "dq2_limit_rad_s": F("float", 50.0, "|dq2 estimate| beyond this trips (0 = off), rad/s", ge=0),
        "jump_limit_rad": F("float", 0.5, "encoder step per tick beyond this trips (0 = off), rad", ge=0),
        "tau_max_nm": F("float", 10.0, "torque clamp, N·m", gt=0),
        "max_consecutive_overruns": F("int", 50, "this many periods missed in a row trip (0 = off)",
                                      ge=0, le=1_000_000),
        "heartbeat_timeout_s": F("float", 0.5, "supervisor heartbeat missing this long trips (0 = off), s",
                                 ge=0, le=60),
        "encoder_stale_s": F("float", 0.0, "an encoder reading unchanged this long while armed "
                             "trips (a stuck counter; 0 = off, as for regulation at a constant "
                             "reference), s", ge=0, le=60),
        "encoder_stuck_rad": F("float", 0.15, "a joint's counter holding still while the model, "
                               "under the applied torque, predicts it moved this far trips "
                               "(encoder_stuck; 0 = off), rad", ge=0, le=10),
    },
    "experiment": {
        "duration_s": F("float", 15.0, "length of the run (its records are kept in memory: "
                        "about 9 MB per minute at 1 kHz), s", gt=0, le=86400),
        "window_s": F("floats", [8.71, 15.0], "[t1, t2] of the indexes, s", length=2, ge=0),
    },
    "arming": {
        "catch_q2_rad": F("float", 0.05, "arming needs |q2| within this, rad", gt=0),
        "catch_speed_rad_s": F("float", 0.5, "and both joint speed estimates within this, rad/s", gt=0),
        "catch_hold_s": F("float", 0.2, "held for this long, s", ge=0, le=60),
        "timeout_s": F("float", 0.0, "give up an arm request after this (0 = wait), s", ge=0),
    },
    "backend": {
        "kind": F("str", "sim", "the I/O: the simulated plant or the Sensoray 626",
                  choices=("sim", "s626")),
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
                                gt=0, nullable=True),
            "pendulum_at_start": F("str", None, "where the pendulum is when the backend opens: "
                                   "'hanging' (q2 = pi) or 'upright' (q2 = 0)",
                                   choices=("hanging", "upright"), nullable=True),
            "amp_gain_a_per_v": F("float", None, "servo amplifier gain in current mode, A/V",
                                  gt=0, nullable=True),
            "motor_kt_nm_per_a": F("float", None, "motor torque constant, N·m/A", gt=0, nullable=True),
            "tau_max_nm": F("float", None, "the amplifier and motor limit as torque, N·m "
                            "(saturation before the DAC code)", gt=0, nullable=True),
            "preload": F("int", 0x800000, "counter preload", ge=0, le=0xFFFFFF),
            "io": F("str", "combined", "'combined': one insnlist per tick (DAC and encoders at "
                    "the end of the tick); 'split': encoders at its start, DAC at its end",
                    choices=("combined", "split")),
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
            "amp_enable_drop_s": F("float", 0.02, "with backend.s626.charge_pump.enabled: the "
                                   "simulated amplifier is disabled (no torque) this long after "
                                   "the pump stops toggling, s", gt=0, le=60),
        },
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
                            "(0 = run until disarmed), s", ge=0),
        "user": F("str", None, "the user the daemon runs as (a name or uid, e.g. furuta-rt "
                  "under systemd): clients trust a control socket owned by it, root or "
                  "themselves only", nullable=True),
    },
}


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


def validate(raw: Any, schema: Schema = SCHEMA, path: str = "", source: str = "",
             errors: Optional[List[ConfigError]] = None) -> Dict[str, Any]:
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
            hint = (f" ({sub} was renamed to {RENAMED[sub]}: see docs/changelog.md)"
                    if sub in RENAMED else _suggest(str(key), list(schema)))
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
            raise ConfigError(dotted, part, f"an existing key path; under {where} there are "
                              + (", ".join(sorted(options)) if options else "no keys")
                              + _suggest(part, options))
        node = node[part]
        done.append(part)
    return node


def apply_override(raw: Dict[str, Any], assignment: str, schema: Schema = SCHEMA) -> None:
    """Apply one ``KEY.PATH=VALUE`` (the value is read as YAML) to a raw config."""
    if "=" not in assignment:
        raise ConfigError("--set", assignment, "KEY.PATH=VALUE, e.g. controller.fl.kp=3")
    dotted, _, text = assignment.partition("=")
    dotted = dotted.strip()
    node = schema_node(dotted, schema)
    if _is_section(node):
        raise ConfigError(dotted, text, "a value, not a section: use one of "
                          + ", ".join(f"{dotted}.{k}" for k in sorted(node)))
    try:
        value = yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError as e:
        raise ConfigError(dotted, text, f"a YAML value ({e.__class__.__name__})") from None
    target = raw
    parts = dotted.split(".")
    for part in parts[:-1]:
        nxt = target.get(part)
        if not isinstance(nxt, dict):
            nxt = {}
            target[part] = nxt
        target = nxt
    target[parts[-1]] = value


def load_config_text(text: str, overrides: Sequence[str] = (), source: str = "<string>") -> Dict[str, Any]:
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "somewhere"
        raise ConfigError("", f"unreadable YAML at {where}", "a YAML mapping", source) from None
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError("", raw, "a YAML mapping at the top level", source)
    for ov in overrides:
        apply_override(raw, ov)
    return validate(raw, source=source)


def load_config(path: Union[str, Path], overrides: Sequence[str] = ()) -> Dict[str, Any]:
    """Read, override and validate a YAML config file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ConfigError("--config", str(p), f"a readable YAML file ({e.strerror})") from None
    return load_config_text(text, overrides, source=str(p))


def get_path(cfg: Dict[str, Any], dotted: str) -> Any:
    node: Any = cfg
    for part in dotted.split("."):
        node = node[part]
    return node

