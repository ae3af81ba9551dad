"""Configuration: the schema and YAML loading (:mod:`.schema`), the typed,
immutable :class:`Config` generated from it (:mod:`.types`, by :mod:`.gen`),
the replace that derives one config from another (:mod:`.derive`) and the
findings the cross-field checks report (:mod:`.findings`).

Below the edges a configuration is a :class:`Config`, read as attributes
(``cfg.loop.period_s``); :meth:`Config.to_dict` gives plain data for the
edges (the run-log header, the socket's ``get``, summaries).  Here
:func:`validate` and :func:`defaults` give a :class:`Config`; the checked
dict they are built from is :func:`furuta_rt.config.schema.validate`'s.

The names most callers need are re-exported here from :mod:`.schema`; the
checks are imported from :mod:`furuta_rt.engine.checks` explicitly, because
they look at the hardware backends (which themselves read the schema).
"""

from furuta_rt.config.derive import (
    backend_section,
    controller_section,
    default_config,
    model_theta,
    plant_model_theta,
    replace,
)
from furuta_rt.config.derive import default_config as defaults
from furuta_rt.config.derive import validate_config as validate
from furuta_rt.config.schema import (
    SCHEMA,
    THETA_PAPER,
    THETA_UNITS,
    ConfigError,
    DocumentError,
    Field,
    apply_override,
    blame,
    get_path,
    load_config,
    load_config_text,
    override_paths,
    parse_document,
    read_text,
    schema_node,
)
from furuta_rt.config.section import Section
from furuta_rt.config.types import Config

__all__ = [
    "Config",
    "Section",
    "backend_section",
    "controller_section",
    "default_config",
    "model_theta",
    "plant_model_theta",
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
