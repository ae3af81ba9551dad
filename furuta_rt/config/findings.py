"""A finding of a config check: the key path, the value and what is allowed.

Its own module so that both the cross-field checks (:mod:`.checks`) and the
hardware backends (which report the rig values they miss) can use it without
importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from furuta_rt.config.field import ConfigError
from furuta_rt.config.section import plain
from furuta_rt.config.yamlio import brief


@dataclass(frozen=True)
class Finding:
    level: str  # "error" or "warning"
    path: str
    value: Any
    allowed: str

    def __post_init__(self) -> None:  # a Config's tuple shown and compared as YAML's list
        object.__setattr__(self, "value", plain(self.value))

    def __str__(self) -> str:
        return f"{self.level}: {self.text}"

    @property
    def text(self) -> str:
        """The finding without its level (a caller that prints "warning:" adds it)."""
        got = "null" if self.value is None else brief(self.value)  # YAML's word for None
        return f"{self.path}: got {got}; allowed: {self.allowed}"

    def as_error(self, source: str = "") -> ConfigError:
        return ConfigError(self.path, self.value, self.allowed, source)
