"""The building blocks of the schema: a configurable value (:class:`Field`:
its type, default, documentation and allowed range, and how a raw YAML value
is checked against it) and the error that names a key path, the value and
what is allowed (:class:`ConfigError`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Optional, Sequence, Union

from furuta_rt.config.yamlio import brief


class ConfigError(ValueError):
    """A configuration value is not allowed.  ``path`` is the dotted key."""

    def __init__(self, path: str, value: Any, allowed: str, source: str = "") -> None:
        self.path = path
        self.value = value
        self.allowed = allowed
        self.source = source
        if source.startswith("--set") or source == "set":
            where = f" from {source}"
        else:
            where = f" in {source}" if source else ""
        got = "null (not set)" if value is None else brief(value)
        shown = path if len(path) <= 120 else path[:117] + "..."  # a --set path is the user's
        super().__init__(f"{shown or '(top level)'}{where}: got {got}; allowed: {allowed}")

    def from_source(self, source: str) -> ConfigError:
        """The same error, said to come from ``source``."""
        return type(self)(self.path, self.value, self.allowed, source)


class DocumentError(ConfigError):
    """A config that is not read at all (not text, not YAML, a duplicate key,
    past the bounds): where and why, with the parser's own description."""

    def __init__(self, what: str, source: str = "", path: str = "") -> None:
        self.what = what
        ValueError.__init__(self, f"{source or '<string>'}: {what}")
        self.path, self.value, self.allowed, self.source = path, None, what, source

    def from_source(self, source: str) -> ConfigError:
        return DocumentError(self.what, source, self.path)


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
                if isinstance(value, str) and value.lower() in _YAML11_BOOLS:
                    raise ConfigError(
                        path,
                        value,
                        "true or false (yes, no, on and off are strings in YAML 1.2)",
                        source,
                    )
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
                isinstance(v, (str, int)) and not isinstance(v, bool) for v in value
            ):
                raise bad()
            return [str(v) for v in value]
        if self.kind == "ints":
            if isinstance(value, (list, tuple)):
                value = [_integral(v) for v in value]
            if (
                not isinstance(value, (list, tuple))
                or (self.length is not None and len(value) != self.length)
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
            ):
                raise bad()
            for v in value:
                self._check_bounds(v, bad)
            return list(value)
        if self.kind == "int":
            value = _integral(value)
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


_YAML11_BOOLS = {"yes", "no", "on", "off", "y", "n"}


def _integral(value: Any) -> Any:
    """1e3 (a float in YAML 1.2) for an integer key: 1000, as written."""
    if (
        isinstance(value, float)
        and math.isfinite(value)
        and value.is_integer()
        and abs(value) < 2**53
    ):
        return int(value)
    return value
