"""Configuration: the schema and YAML loading (:mod:`.schema`), the
cross-field checks (:mod:`.checks`) and the findings they report
(:mod:`.findings`).

The names most callers need are re-exported here from :mod:`.schema`; the
checks are imported from :mod:`furuta_rt.engine.checks` explicitly, because
they look at the hardware backends (which themselves read the schema).
"""

from furuta_rt.config.derive import replace
from furuta_rt.config.schema import (
    SCHEMA,
    THETA_PAPER,
    THETA_UNITS,
    ConfigError,
    DocumentError,
    Field,
    apply_override,
    blame,
    defaults,
    get_path,
    load_config,
    load_config_text,
    override_paths,
    parse_document,
    read_text,
    schema_node,
    validate,
)

__all__ = [
    "SCHEMA",
    "THETA_PAPER",
    "THETA_UNITS",
    "ConfigError",
    "DocumentError",
    "Field",
    "apply_override",
    "blame",
    "defaults",
    "get_path",
    "load_config",
    "load_config_text",
    "override_paths",
    "parse_document",
    "read_text",
    "replace",
    "schema_node",
    "validate",
]
