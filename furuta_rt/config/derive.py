"""A derived config: a replace that validates again, and the typed lookups
that depend on a value (the controller's section by ``controller.kind``, the
backend's by ``backend.kind``).

Code that needs a config like another one but for a few values (the
excitation run of identification, the stand-ins of an uncalibrated rig, a
tuner's strict values, a sweep point) asks :func:`replace` instead of
deep-copying and mutating, so that the derived config obeys the same schema
(types, bounds, choices) as one read from a file, and an error names the key
path.  The schema's checks are per key (cross-field findings are
engine/checks'), so checking the changed keys is checking the whole config:
the others were checked when ``cfg`` was built.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any, Dict, List, Mapping, Optional

from furuta_rt.config.field import ConfigError
from furuta_rt.config.frozen import build, freeze
from furuta_rt.config.schema import SCHEMA, _is_section, defaults, schema_node, validate
from furuta_rt.config.section import Section
from furuta_rt.config.types import Config

if TYPE_CHECKING:  # (not at import: the generator runs while types.py may be stale)
    from furuta_rt.config.types import BackendSection, ControllerSection

_DEFAULT: List[Config] = []


def default_config() -> Config:
    """The full default configuration (built once: it is immutable)."""
    if not _DEFAULT:
        _DEFAULT.append(build(defaults()))
    return _DEFAULT[0]


def validate_config(raw: Any, source: str = "") -> Config:
    """A raw mapping checked by the schema (defaults filled in), typed."""
    return build(validate(raw, SCHEMA, source=source))


def _with(sec: Section, changes: Dict[str, Any]) -> Section:
    """``sec`` with its fields in ``changes`` (a value, or for a section the
    changes below it) replaced: a new frozen section sharing the rest.  The
    values are checked already, so the copy skips __init__ (dataclasses.replace
    costs about ten times as much, and a sweep point sets some 20 keys)."""
    fields = dict(sec.__dict__)
    for key, value in changes.items():
        fields[key] = _with(fields[key], value) if isinstance(value, dict) else value
    out = object.__new__(type(sec))
    out.__dict__.update(fields)
    return out


@functools.lru_cache(maxsize=4096)
def _node(dotted: str) -> Any:
    """The schema node at a dotted key (or a ConfigError naming it)."""
    return schema_node(dotted, SCHEMA)


def _raw(value: Any) -> Any:
    """A value as YAML would give it (a tuple of a Config as a list)."""
    if isinstance(value, tuple):
        return [_raw(v) for v in value]
    return value


def replace(cfg: Config, changes: Mapping[str, Any], source: str = "a derived config") -> Config:
    """``cfg`` with each dotted key of ``changes`` set to its value, checked by
    the schema again (a ConfigError names the key path and says it comes from
    ``source``).  ``cfg`` is not changed (it cannot be)."""
    if not isinstance(cfg, Config):
        raise TypeError(f"replace: a Config, not {type(cfg).__name__}")
    tree: Dict[str, Any] = {}  # the checked values by section
    for dotted, value in changes.items():
        try:
            node = _node(dotted)
        except ConfigError as e:
            raise e.from_source(source) from None
        if _is_section(node):
            raise ConfigError(dotted, value, "a key, not a section", source)
        checked = freeze(node.coerce(dotted, _raw(value), source))
        *path, last = dotted.split(".")
        at = tree
        for part in path:
            at = at.setdefault(part, {})
        at[last] = checked
    out = _with(cfg, tree)
    assert isinstance(out, Config)
    return out


def controller_section(cfg: Config, kind: Optional[str] = None) -> ControllerSection:
    """The section ``controller.<kind>`` (``controller.kind`` by default)."""
    name = cfg.controller.kind if kind is None else kind
    sec = getattr(cfg.controller, name, None)
    if not isinstance(sec, Section):
        raise KeyError(f"controller.{name}: no such section")
    return sec  # type: ignore[return-value]  # a section of controller: one of the Union


def backend_section(cfg: Config, kind: Optional[str] = None) -> Optional[BackendSection]:
    """The section ``backend.<kind>`` (``backend.kind`` by default), or None
    for a kind without one (sim: plant.*)."""
    name = cfg.backend.kind if kind is None else kind
    sec = getattr(cfg.backend, name, None)
    return sec if isinstance(sec, Section) else None  # type: ignore[return-value]


def model_theta(cfg: Config) -> List[float]:
    """theta1..theta9 of the controllers' model (``model.theta1..9``)."""
    m = cfg.model
    return [
        m.theta1,
        m.theta2,
        m.theta3,
        m.theta4,
        m.theta5,
        m.theta6,
        m.theta7,
        m.theta8,
        m.theta9,
    ]


def plant_model_theta(cfg: Config) -> List[Optional[float]]:
    """``plant.model.theta1..9`` of the simulated rig (None: model.<key>)."""
    m = cfg.plant.model
    return [
        m.theta1,
        m.theta2,
        m.theta3,
        m.theta4,
        m.theta5,
        m.theta6,
        m.theta7,
        m.theta8,
        m.theta9,
    ]
