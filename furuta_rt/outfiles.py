"""Output files and directories, checked before any work and created safely
(docs/safety.md, "outputs").

Before the work (:func:`check_file`, :func:`check_dir`):

* a file that exists -- or a symbolic link, even a dangling one -- is not
  overwritten without ``force``; a directory that holds files is not
  written into without ``force``;
* the name checked is the one the writer really uses (``suffix``);
* no component of the path may be a symbolic link of another user (as the
  kernel's ``fs.protected_symlinks`` does for sticky directories): such a
  link could send the output anywhere its owner likes;
* an output directory must be this user's own and not writable by others:
  writing into a directory another user made lets them plant links at the
  names about to be written (``results.csv -> /etc/shadow``), or swap them
  under the writer.

When writing (:func:`atomic_path`, :func:`write_text`, :func:`replace_all`):
every file is written under a fresh name (``mkstemp``: ``O_EXCL``, so never
through an existing link) in its directory and renamed over the final name;
a rename replaces a link at that name instead of following it.  A failed
write leaves nothing half-written behind.
"""

from __future__ import annotations

import contextlib
import os
import pwd
import shutil
import stat
import tempfile
from pathlib import Path
from typing import Iterator, Optional, Union

PathLike = Union[str, "os.PathLike[str]"]


class OutputError(ValueError):
    """An output that cannot or must not be written: the message says why
    and what to do.  Raised before any work."""


def _who(uid: int) -> str:
    try:
        return f"{pwd.getpwuid(uid).pw_name} (uid {uid})"
    except KeyError:
        return f"uid {uid}"


def _no_foreign_links(p: Path, option: str) -> None:
    """No existing component of p is a symbolic link of someone but root or
    this user."""
    me = os.geteuid()
    cur = Path(p.anchor) if p.is_absolute() else Path(".")
    for part in p.parts[1:] if p.is_absolute() else p.parts:
        cur = cur / part
        try:
            st = os.lstat(cur)
        except FileNotFoundError:
            return
        except OSError as e:
            raise OutputError(f"{option} {p}: cannot check {cur} ({e.strerror})") from None
        if stat.S_ISLNK(st.st_mode) and st.st_uid not in (0, me):
            raise OutputError(
                f"{option} {p}: {cur} is a symbolic link of {_who(st.st_uid)}: refusing to "
                "follow another user's link for an output; give a path of your own"
            )


def _own_dir(d: Path, option: str, shown: Path) -> None:
    st = os.stat(d)
    if st.st_uid != os.geteuid():
        raise OutputError(
            f"{option} {shown}: the directory {d} belongs to {_who(st.st_uid)}, not to you: "
            "refusing to write into another user's directory (they could plant links at "
            "the names written); give a directory of your own"
        )
    if st.st_mode & stat.S_IWOTH:
        raise OutputError(
            f"{option} {shown}: others may write the directory {d} (mode "
            f"{stat.S_IMODE(st.st_mode):04o}); chmod o-w it or give another directory"
        )


def check_file(path: PathLike, force: bool, option: str, suffix: Optional[str] = None) -> Path:
    """An output file, checked before any work; returns the name the writer
    uses (``suffix`` appended when it is missing, as numpy's savez does)."""
    p = Path(path)
    if suffix and p.suffix != suffix:
        p = p.with_name(p.name + suffix)
    _no_foreign_links(p, option)
    if p.is_dir():
        raise OutputError(f"{option} {p}: is a directory; give a file name")
    if os.path.lexists(p) and not force:
        what = "a dangling symbolic link" if not p.exists() else "the file"
        raise OutputError(f"{option} {p}: {what} exists; use --force to overwrite it")
    parent = p.parent
    if not parent.is_dir():
        raise OutputError(f"{option} {p}: the directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {p}: the directory {parent} is not writable")
    return p


def check_dir(path: PathLike, force: bool, option: str, create: bool = True) -> Path:
    """An output directory: made here (this user's), or one of this user's
    that is empty (or any of this user's with ``force``).  ``create=False``
    (before the work): one that does not exist yet is only checked to be
    makeable; call again with ``create=True`` when writing (that one checks
    the owner again: someone may have made it meanwhile)."""
    p = Path(path)
    _no_foreign_links(p, option)
    if os.path.lexists(p) and not p.is_dir():
        raise OutputError(f"{option} {p}: exists and is not a directory")
    if not p.exists() and not create:
        anc = p.absolute().parent
        while not anc.exists():
            anc = anc.parent
        if not anc.is_dir() or not os.access(anc, os.W_OK | os.X_OK):
            raise OutputError(f"{option} {p}: cannot create it: {anc} is not writable")
        return p
    if not p.exists():
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.mkdir(mode=0o755)
        except FileExistsError:
            pass  # made meanwhile: checked as one that exists
        except OSError as e:
            raise OutputError(f"{option} {p}: cannot create the directory ({e.strerror})") from None
        else:
            return p
    _own_dir(p, option, p)
    if not force and any(os.scandir(p)):
        raise OutputError(
            f"{option} {p}: the directory exists and is not empty; use --force to write "
            "into it (files of the same names are replaced)"
        )
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {p}: the directory is not writable")
    return p


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """A fresh name beside ``path`` (same suffix) to write to; renamed over
    ``path`` when the block ends without an error, removed otherwise."""
    p = Path(path)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=p.suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    m = os.umask(0o022)
    os.umask(m)
    return m


def write_text(path: PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


@contextlib.contextmanager
def staging_dir(out: Path) -> Iterator[Path]:
    """A private directory inside ``out`` to write every output to; its files
    are then renamed into ``out`` (:func:`replace_all`); removed at the end."""
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=".staging-"))
    try:
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def replace_all(staged: Path, out: Path) -> None:
    """Rename each file of ``staged`` over its name in ``out`` (a link there
    is replaced, not followed)."""
    mode = 0o666 & ~_umask()
    for f in sorted(staged.iterdir()):
        os.chmod(f, mode)
        os.replace(f, out / f.name)
