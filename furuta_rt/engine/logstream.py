"""Reading a run log block by block (furuta_rt/engine/logs.py has the format).

:func:`open_run` reads and checks the header only; :meth:`RunStream.blocks`
then yields the records and events one block at a time, so that an
export or a listing holds one block (at most the records of one drain
flush, ~0.1 s) instead of the whole file.  :func:`logs.read_run` is the
same reading gathered into arrays.

The header is checked before anything trusts it:

* its CRC-32 (``FRLOG2``: stored right after the header's length) must
  match, so an edited ``period_s`` or column offset is refused instead of
  changing the exports silently.  A checksum detects damage and edits by
  hand; it is no signature (whoever can write the file can write a new
  checksum): the log directory's modes decide who can;
* it must be a JSON object whose ``columns`` are objects with a text
  ``name``, a plain numeric ``dtype`` (no objects, no sub-arrays), an
  ``offset`` that keeps the column inside ``record_size``; ``config`` an
  object; the header at most :data:`MAX_HEADER_BYTES`;
* an event that is not a JSON object is an error naming its offset.

Logs written before the checksum (``FRLOG1``) still read, with
``header_verified`` False (the commands warn).
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Dict, Iterator, Optional, Sequence, Tuple, Union

import numpy as np

MAGIC_V1 = b"FRLOG1\n"
MAGIC_V2 = b"FRLOG2\n"
BLOCK_MAGIC = 0x4B4C4246  # "FBLK" little-endian
KIND_RECORDS = 1
KIND_EVENT = 2
BLOCK_HDR = struct.Struct("<IIII")
#: the largest header read (a config is a few KiB)
MAX_HEADER_BYTES = 4 * 1024 * 1024
#: the largest block read at once (a drain flush is ~100 records of ~150 bytes)
MAX_BLOCK_BYTES = 256 * 1024 * 1024
#: the largest record (the C fr_record is ~150 bytes)
MAX_RECORD_BYTES = 4096


class LogFormatError(Exception):
    """A run log that cannot be read; says where (logs.LogError subclasses it)."""


def header_bytes(hdr: Dict[str, Any], default: Any) -> bytes:
    """The file's start for a header: magic, length, CRC-32, JSON."""
    body = json.dumps(hdr, default=default).encode()
    return MAGIC_V2 + struct.pack("<II", len(body), zlib.crc32(body) & 0xFFFFFFFF) + body


def _need(f: BinaryIO, n: int, p: Path, what: str, off: int, err: type) -> bytes:
    b = f.read(n)
    if len(b) < n:
        raise err(f"{p}: truncated in the {what} at offset {off}")
    return b


def dtype_of(
    p: Path, hdr: Any, err: type = LogFormatError, required: Sequence[str] = ()
) -> np.dtype:
    """The record dtype the header describes, checked (see the module's doc)."""
    bad = f"{p}: the header does not describe its columns"
    if not isinstance(hdr, dict):
        raise err(f"{p}: the header is not a JSON object")
    if "config" in hdr and not isinstance(hdr["config"], dict):
        raise err(f"{p}: the header's config is not an object (a mapping of sections)")
    for sec, v in (hdr.get("config") or {}).items():
        if not isinstance(v, dict):
            raise err(f"{p}: the header's config.{str(sec)[:40]} is not an object")
    if not isinstance(hdr.get("start_time", ""), str):
        raise err(f"{p}: the header's start_time is not text")
    vers = hdr.get("versions", {})
    if not isinstance(vers, dict) or not all(isinstance(x, str) for x in vers.values()):
        raise err(f"{p}: the header's versions are not an object of texts")
    cols, size = hdr.get("columns"), hdr.get("record_size")
    if not isinstance(cols, list) or not cols or len(cols) > 256:
        raise err(f"{bad} (columns: a list of 1..256 objects)")
    if isinstance(size, bool) or not isinstance(size, int) or not 0 < size <= MAX_RECORD_BYTES:
        raise err(f"{bad} (record_size: an integer 1..{MAX_RECORD_BYTES})")
    names, formats, offsets = [], [], []
    for i, c in enumerate(cols):
        if not isinstance(c, dict):
            raise err(f"{bad} (column {i} is not an object)")
        name, dt, off = c.get("name"), c.get("dtype"), c.get("offset")
        if not isinstance(name, str) or not name or not isinstance(dt, str):
            raise err(f"{bad} (column {i}: a text name and dtype)")
        try:
            d = np.dtype(dt)
        except (TypeError, ValueError):
            raise err(f"{bad} (column {name}: dtype {dt[:40]!r})") from None
        if d.kind not in "biuf" or d.shape or d.fields is not None:
            raise err(f"{bad} (column {name}: dtype {dt[:40]!r} is not a plain number)")
        if isinstance(off, bool) or not isinstance(off, int) or not 0 <= off <= size - d.itemsize:
            raise err(f"{bad} (column {name}: offset {off!r} outside the {size}-byte record)")
        names.append(name)
        formats.append(d)
        offsets.append(off)
    missing = [n for n in required if n not in names]
    if missing:
        raise err(f"{bad} (no column {', '.join(missing[:5])}: not a log of this version)")
    try:
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size})
    except (TypeError, ValueError) as e:
        raise err(f"{bad} ({str(e)[:80]})") from None


@dataclass
class RunStream:
    path: Path
    header: Dict[str, Any]
    dtype: np.dtype
    header_verified: bool
    data_offset: int
    truncated_at: Optional[int] = None
    err: type = LogFormatError

    def blocks(self) -> Iterator[Tuple[int, Any]]:
        """(KIND_RECORDS, records) or (KIND_EVENT, event dict), in file order;
        a cut at the end sets ``truncated_at``; damage raises."""
        p, err = self.path, self.err
        try:
            f = open(p, "rb")
        except OSError as e:
            raise err(f"{p}: cannot read ({e.strerror})") from None
        with f:
            f.seek(self.data_offset)
            while True:
                off = f.tell()
                bh = f.read(BLOCK_HDR.size)
                if not bh:
                    return
                if len(bh) < BLOCK_HDR.size:
                    self.truncated_at = off
                    return
                magic, kind, n, crc = BLOCK_HDR.unpack(bh)
                if magic != BLOCK_MAGIC:
                    raise err(f"{p}: corrupt block at offset {off} (bad block magic)")
                if n > MAX_BLOCK_BYTES:
                    raise err(f"{p}: corrupt block at offset {off} (length {n})")
                payload = f.read(n)
                if len(payload) < n:
                    self.truncated_at = off
                    return
                if zlib.crc32(payload) & 0xFFFFFFFF != crc:
                    raise err(f"{p}: corrupt block at offset {off} (checksum mismatch)")
                if kind == KIND_RECORDS:
                    if n % self.dtype.itemsize:
                        raise err(
                            f"{p}: corrupt block at offset {off} (size {n} is not a "
                            f"multiple of the record size {self.dtype.itemsize})"
                        )
                    yield kind, np.frombuffer(payload, dtype=self.dtype)
                elif kind == KIND_EVENT:
                    try:
                        ev = json.loads(payload)
                    except ValueError:
                        raise err(f"{p}: corrupt event at offset {off}") from None
                    if not isinstance(ev, dict):
                        raise err(f"{p}: corrupt event at offset {off} (not a JSON object)")
                    yield kind, ev
                else:
                    raise err(f"{p}: unknown block kind {kind} at offset {off}")


def open_run(
    path: Union[str, Path], err: type = LogFormatError, required: Sequence[str] = ()
) -> RunStream:
    """The header, checked; the blocks are read by :meth:`RunStream.blocks`."""
    p = Path(path)
    try:
        f = open(p, "rb")
    except OSError as e:
        raise err(f"{p}: cannot read ({e.strerror})") from None
    with f:
        magic = f.read(len(MAGIC_V2))
        if magic not in (MAGIC_V1, MAGIC_V2):
            raise err(f"{p}: not a furuta-rt run log (bad magic at offset 0)")
        v2 = magic == MAGIC_V2
        at = len(magic)
        (hlen,) = struct.unpack("<I", _need(f, 4, p, "header", at, err))
        crc = struct.unpack("<I", _need(f, 4, p, "header", at + 4, err))[0] if v2 else None
        if hlen > MAX_HEADER_BYTES:
            raise err(f"{p}: corrupt header at offset {at} (length {hlen})")
        start = f.tell()
        body = _need(f, hlen, p, "header", start, err)
        if crc is not None and zlib.crc32(body) & 0xFFFFFFFF != crc:
            raise err(
                f"{p}: the header's checksum does not match (offset {start}): it was "
                "changed after it was written (period, columns or config edited?) or "
                "is damaged; refusing to read records through it"
            )
        try:
            hdr = json.loads(body)
        except (ValueError, RecursionError):
            raise err(f"{p}: corrupt header at offset {start}") from None
        dtype = dtype_of(p, hdr, err, required)
        return RunStream(p, hdr, dtype, v2, f.tell(), err=err)
