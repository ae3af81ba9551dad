"""The checked dict of :func:`furuta_rt.config.schema.validate` as the typed,
immutable :class:`~furuta_rt.config.types.Config` (lists as tuples)."""

from __future__ import annotations

from typing import Any, Mapping

from furuta_rt.config.section import Section
from furuta_rt.config.types import CLASSES, Config


def freeze(value: Any) -> Any:
    """A checked value as an immutable one: a list as a tuple."""
    if isinstance(value, list):
        return tuple(freeze(v) for v in value)
    return value


def section(checked: Mapping[str, Any], path: str = "") -> Section:
    """The section at ``path`` built from its checked mapping."""
    cls = CLASSES[path]
    kw = {}
    for key, value in checked.items():
        if isinstance(value, dict):
            kw[key] = section(value, f"{path}.{key}" if path else key)
        else:
            kw[key] = freeze(value)
    return cls(**kw)


def build(checked: Mapping[str, Any]) -> Config:
    """The whole configuration from a checked mapping (every key present)."""
    out = section(checked)
    assert isinstance(out, Config)
    return out
