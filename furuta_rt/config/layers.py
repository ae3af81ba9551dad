"""A config layered from several files: ``--config rig.yaml --config model.yaml``.

The files are read as one each is (bounded YAML 1.2, no duplicate keys) and
merged in order, the later winning: mappings are merged key by key at every
depth, anything else (a number, a list, null) is replaced whole.  ``--set``
then beats the merged files, and the defaults fill what no file sets (click
config like black: command line beats file beats defaults).  So applying
`identify`'s model.yaml to a rig config is a second ``--config``, and an
override file that sets only ``controller.fl.kp`` keeps every other value of
the file before it.

A problem with a key is said to come from the last file that set it.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

from furuta_rt.config.field import ConfigError
from furuta_rt.config.frozen import build
from furuta_rt.config.schema import (
    apply_override,
    blame,
    load_config,
    override_paths,
    parse_document,
    read_text,
    validate,
)
from furuta_rt.config.types import Config

PathLike = Union[str, Path]


class Layers(str):
    """The value of a ``--config`` given once or more: as a string, the files
    joined by " + " (what messages name; the file itself when there is one);
    :attr:`paths` the files in order."""

    paths: Tuple[str, ...]

    def __new__(cls, paths: Sequence[PathLike]) -> Layers:
        ps = tuple(str(p) for p in paths)
        if not ps:
            raise ValueError("Layers: no config file")
        s = super().__new__(cls, " + ".join(ps))
        s.paths = ps
        return s


def paths_of(config_path: PathLike) -> Tuple[str, ...]:
    """The files of a --config value (a Layers, or one path)."""
    return config_path.paths if isinstance(config_path, Layers) else (str(config_path),)


def click_callback(ctx: Any, param: Any, value: Any) -> Optional[Layers]:
    """For ``click.option("--config", multiple=True, callback=...)``: None
    when not given, else the Layers of the files in the order given."""
    if not value:
        return None
    return Layers(value)


def merge(base: Any, over: Any) -> Any:
    """``over`` on ``base``: mappings merged key by key (recursively), any
    other value of ``over`` replacing ``base``'s.  Neither is changed."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = {k: copy.deepcopy(v) for k, v in base.items()}
        for k, v in over.items():
            out[k] = merge(base[k], v) if k in base else copy.deepcopy(v)
        return out
    return copy.deepcopy(over)


def read_raw(path: PathLike) -> Dict[str, Any]:
    """One file's raw mapping (an empty file is an empty mapping)."""
    raw = parse_document(read_text(path), str(path))
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ConfigError("", raw, "a YAML mapping at the top level", str(path))
    return raw


def _sets(raw: Any, dotted: str) -> bool:
    node = raw
    for part in dotted.split(".") if dotted else []:
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def owner(e: ConfigError, files: Sequence[str], raws: Sequence[Any]) -> ConfigError:
    """The error said to come from the last file that sets its key (or a
    section above it); as it was when none does (a default, or --set)."""
    if e.source.startswith("--set") or not e.path:
        return e
    parts = e.path.split(".")
    for depth in range(len(parts), 0, -1):
        key = ".".join(parts[:depth])
        for f, raw in reversed(list(zip(files, raws))):
            if _sets(raw, key):
                return e.from_source(f)
    return e


def merged_raw(files: Sequence[str]) -> Tuple[Dict[str, Any], List[Dict[str, Any]]]:
    """(the merged mapping, each file's own)."""
    raws = [read_raw(f) for f in files]
    out: Dict[str, Any] = {}
    for r in raws:
        out = merge(out, r)
    return out, raws


def load(config_path: PathLike, overrides: Sequence[str] = ()) -> Config:
    """Read, merge, override and validate the files of ``config_path``."""
    files = paths_of(config_path)
    if len(files) == 1:
        return load_config(files[0], overrides)
    raw, raws = merged_raw(files)
    paths = [apply_override(raw, ov) for ov in overrides]
    try:
        return build(validate(raw, source=" + ".join(files)))
    except ConfigError as e:
        raise owner(blame(e, paths), files, raws) from None


__all__ = [
    "Layers",
    "paths_of",
    "click_callback",
    "merge",
    "load",
    "override_paths",
    "merged_raw",
    "owner",
    "read_text",
]
