"""A derived config: a replace that validates again.

Code that needs a config like another one but for a few values (the
excitation run of identification, the stand-ins of an uncalibrated rig, a
tuner's strict values) asks :func:`replace` instead of deep-copying and
mutating, so that the derived config obeys the same schema (types, bounds,
choices) as one read from a file, and an error names the key path.
"""

from __future__ import annotations

import copy
from typing import Any, Dict, Mapping

from furuta_rt.config.field import ConfigError
from furuta_rt.config.schema import SCHEMA, Schema, _is_section, schema_node, validate


def replace(
    cfg: Mapping[str, Any],
    changes: Mapping[str, Any],
    source: str = "a derived config",
    schema: Schema = SCHEMA,
) -> Dict[str, Any]:
    """``cfg`` with each dotted key of ``changes`` set to its value, checked by
    the schema again (a ConfigError names the key path and says it comes from
    ``source``).  ``cfg`` is not changed."""
    raw: Dict[str, Any] = copy.deepcopy(dict(cfg))
    for dotted, value in changes.items():
        try:
            node = schema_node(dotted, schema)
        except ConfigError as e:
            raise e.from_source(source) from None
        if _is_section(node):
            raise ConfigError(dotted, value, "a key, not a section", source)
        *path, last = dotted.split(".")
        at = raw
        for part in path:
            at = at.setdefault(part, {})
        at[last] = copy.deepcopy(value)
    return validate(raw, schema, source=source)
