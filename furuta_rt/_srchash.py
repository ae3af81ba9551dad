"""The C core's sources, hashed: the build embeds the hash (``_build.py``)
and the import compares it with the tree beside the package (an editable
install), so that a C edit without a rebuild is never tested as stale C.

No imports but the standard library: ``_build.py`` loads this file by its
path, before the package is importable.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Optional

#: what rebuilds the C core of an editable install (README.md)
REBUILD = "pip install -e ."


def source_hash(csrc: Path) -> str:
    """sha256 over every C source and header under csrc/ (the simulated
    board's included), names and contents, in a fixed order."""
    h = hashlib.sha256()
    for p in sorted(csrc.rglob("*")):
        if p.suffix in (".c", ".h") and p.is_file():
            h.update(p.relative_to(csrc).as_posix().encode() + b"\0")
            h.update(p.read_bytes() + b"\0")
    return h.hexdigest()


def source_tree(package_dir: Path) -> Optional[Path]:
    """csrc/ of the source tree the package sits in (an editable install),
    or None (an installed wheel or sdist carries no tree beside it)."""
    root = package_dir.parent
    if (root / "csrc" / "furuta.h").is_file() and (root / "pyproject.toml").is_file():
        return root / "csrc"
    return None


class StaleBuildError(ImportError):
    """The built C core is not the one the tree's sources (or the record
    schema) describe: rebuild it.  The command line reports it in one line
    (furuta_rt/entry.py), never as a traceback."""


def check_fresh(ffi: Any, lib: Any, package_dir: Path) -> None:
    """Raise ImportError if the built core's sources are not the tree's."""
    csrc = source_tree(package_dir)
    if csrc is None:
        return
    embedded = getattr(lib, "fr_build_source_hash", None)  # None: built before the check
    built = ffi.string(embedded()).decode() if embedded is not None else None
    if built != source_hash(csrc):
        raise StaleBuildError(
            f"furuta_rt: the C core ({package_dir}) was built from other sources than "
            f"those in {csrc} now (edited since the build?): rebuild it with "
            f"`{REBUILD}` in {csrc.parent}"
        )
