"""The base of the generated configuration types (:mod:`.types`): a frozen
section that turns back into plain data at the edges (:meth:`Section.to_dict`:
the run-log header, the socket's ``get``, summaries, sweep point records).

Kept apart from the generated module so that the generator writes data
classes only."""

from __future__ import annotations

import dataclasses
from typing import Any, Dict


class Section:
    """A frozen section of the configuration (a generated dataclass)."""

    __slots__ = ()

    def to_dict(self) -> Dict[str, Any]:
        """The section as plain dicts, lists and scalars (JSON-able)."""
        out: Dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            out[f.name] = plain(getattr(self, f.name))
        return out


def plain(value: Any) -> Any:
    """A config value as plain data: a section as a dict, a tuple as a list."""
    if isinstance(value, Section):
        return value.to_dict()
    if isinstance(value, tuple):
        return [plain(v) for v in value]
    return value
