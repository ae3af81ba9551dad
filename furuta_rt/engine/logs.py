"""Run logs: self-describing, written incrementally, crash-safe.

A run file (``<log dir>/run-YYYYmmdd-HHMMSS-<controller>.frlog``) is

* ``FRLOG2\\n`` (7 bytes), then a u32 length, the u32 CRC-32 of the header
  and the JSON header: format version, start time, the config, package and
  core versions, the record dtype (numpy ``descr``) with one unit per
  column (``FRLOG1`` files, without the CRC, still read: logstream.py);
* then blocks, each ``u32 magic, u32 kind, u32 payload bytes, u32 crc32`` and
  the payload.  kind 1: records (``n * record_size`` bytes, the C
  ``fr_record`` layout); kind 2: an event (JSON: a state change, a
  parameter change, a trip, the stop).

Every block is written with one ``write`` and flushed to the OS when the
drain writes it, so a process killed with SIGKILL leaves a file that reads
back up to its last complete block.  The reader checks every block's
length and CRC: a file cut short (a crash) reads up to the cut, with a
warning naming the offset; a damaged block is an error naming its offset.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Dict, Iterator, List, Mapping, Optional, Tuple, Union

import numpy as np

from furuta_rt import recschema
from furuta_rt.config.section import Section, plain
from furuta_rt.config.types import Config
from furuta_rt.core import RECORD_DTYPE, lib
from furuta_rt.engine import logstream

FILE_MAGIC = logstream.MAGIC_V2
BLOCK_MAGIC = logstream.BLOCK_MAGIC
KIND_RECORDS = logstream.KIND_RECORDS
KIND_EVENT = logstream.KIND_EVENT
BLOCK_HDR = logstream.BLOCK_HDR
FORMAT_VERSION = 2
SUFFIX = ".frlog"

#: each record field's unit, from the record schema (one description)
UNITS: Dict[str, str] = recschema.units()


class LogError(logstream.LogFormatError):
    """A log file that cannot be read; says where."""


# ---- writing -----------------------------------------------------------------


def versions() -> Dict[str, str]:
    import platform

    try:
        from importlib.metadata import version

        pkg = version("furuta-rt")
    except Exception:  # pragma: no cover - not installed as a distribution
        pkg = "unknown"
    return {
        "furuta_rt": pkg,
        "record_size": str(RECORD_DTYPE.itemsize),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }


#: the record's columns (RECORD_DTYPE is a structured dtype)
FIELDS: Mapping[str, Any] = RECORD_DTYPE.fields or {}
NAMES: Tuple[str, ...] = RECORD_DTYPE.names or ()


def header(cfg: Config, extra: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    return {
        "format": "furuta-rt run log",
        "format_version": FORMAT_VERSION,
        "start_time": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "versions": versions(),
        "columns": [
            {"name": n, "dtype": FIELDS[n][0].str, "offset": FIELDS[n][1], "unit": UNITS.get(n, "")}
            for n in NAMES
        ],
        "record_size": RECORD_DTYPE.itemsize,
        "config": cfg.to_dict(),
        **(extra or {}),
    }


def run_file_name(cfg: Config, now: Optional[_dt.datetime] = None) -> str:
    now = now or _dt.datetime.now()
    return f"run-{now:%Y%m%d-%H%M%S}-{cfg.controller.kind}{SUFFIX}"


def create_run(directory: Union[str, Path], cfg: Config, hdr: Dict[str, Any]) -> LogWriter:
    """A new run file in directory, never another run's: two runs started in
    the same second get -2, -3, ... appended to the name."""
    base = run_file_name(cfg)[: -len(SUFFIX)]
    for n in range(1, 1000):
        name = base + (f"-{n}" if n > 1 else "") + SUFFIX
        try:
            return LogWriter(Path(directory) / name, hdr)
        except FileExistsError:
            continue
    raise LogError(f"{directory}: 999 runs named {base}*; clean up the log directory")


class LogWriter:
    """Appends blocks to a run file; each block is one write, flushed."""

    def __init__(self, path: Union[str, Path], hdr: Dict[str, Any]) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o640)
        self._f: Optional[BinaryIO] = os.fdopen(fd, "wb", buffering=0)
        try:
            self._f.write(logstream.header_bytes(hdr, json_default))
        except OSError:  # a full disk: no header-less (0-byte) log left behind
            self._f.close()
            self.path.unlink()
            raise
        self.records_written = 0

    def _block(self, kind: int, payload: bytes) -> None:
        """Append one block, whole or not at all: a short write is continued,
        and a failed one (a full disk) is cut off again, so that the blocks
        written after it still read back."""
        if self._f is None:
            raise LogError(f"{self.path}: already closed")
        crc = zlib.crc32(payload) & 0xFFFFFFFF
        data = memoryview(BLOCK_HDR.pack(BLOCK_MAGIC, kind, len(payload), crc) + payload)
        fd = self._f.fileno()
        start = os.lseek(fd, 0, os.SEEK_CUR)
        try:
            while data:
                n = os.write(fd, data)
                data = data[n:]
        except OSError:
            try:
                os.ftruncate(fd, start)
                os.lseek(fd, start, os.SEEK_SET)
            except OSError:
                pass
            raise

    def records(self, recs: np.ndarray) -> None:
        if len(recs):
            self._block(KIND_RECORDS, np.ascontiguousarray(recs, dtype=RECORD_DTYPE).tobytes())
            self.records_written += len(recs)

    def event(self, kind: str, wall_time: Optional[str] = None, **data: Any) -> None:
        ev = {
            "event": kind,
            "wall_time": wall_time or _dt.datetime.now(_dt.timezone.utc).isoformat(),
            **data,
        }
        self._block(KIND_EVENT, json.dumps(ev, default=json_default).encode())

    def close(self) -> None:
        if self._f is not None:
            os.fsync(self._f.fileno())
            self._f.close()
            self._f = None


def json_default(o: Any) -> Any:
    if isinstance(o, Section):  # a Config (or a section of one) as plain data
        return o.to_dict()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


# ---- reading -------------------------------------------------------------------


@dataclass
class RunLog:
    path: Path
    header: Dict[str, Any]
    records: np.ndarray
    events: List[Dict[str, Any]] = field(default_factory=list)
    truncated_at: Optional[int] = None  # byte offset of an incomplete last block
    header_verified: bool = True  #: False for a log of before the header checksum

    @property
    def lost(self) -> bool:
        """Blocks are missing: dropped by a slow disk or refused by a full one."""
        return any(e.get("event") == "log_dropped" or e.get("log_incomplete") for e in self.events)

    @property
    def complete(self) -> bool:
        return (
            self.truncated_at is None
            and not self.lost
            and any(e.get("event") == "stop" for e in self.events)
        )


def read_run(path: Union[str, Path]) -> RunLog:
    """Read a run file; truncation is reported in ``truncated_at``.  The
    header is checked first (its checksum, its columns: logstream.py)."""
    st = logstream.open_run(path, LogError, NAMES)
    chunks: List[np.ndarray] = []
    events: List[Dict[str, Any]] = []
    for kind, item in st.blocks():
        if kind == KIND_RECORDS:
            chunks.append(item)
        else:
            events.append(item)
    recs = np.concatenate(chunks) if chunks else np.zeros(0, dtype=st.dtype)
    return RunLog(st.path, st.header, recs, events, st.truncated_at, st.header_verified)


def list_runs(log_dir: Union[str, Path]) -> List[Path]:
    """The runs in log_dir (none if it does not exist); LogError if it
    cannot be read, rather than "no runs"."""
    d = Path(log_dir)
    try:
        if not d.is_dir():
            return []
        names = [n for n in os.listdir(d) if n.endswith(SUFFIX) and not n.startswith(".")]
        return sorted(d / n for n in names)
    except OSError as e:
        raise LogError(
            f"cannot list the log directory {d} ({e.strerror}): check its permissions "
            "(the daemon's logs are 0640 in a directory of its group)"
        ) from None


def find_run(log_dir: Union[str, Path], run: str) -> Path:
    """A run by path, file name, or a unique part of its name ("latest" too)."""
    p = Path(run)
    if p.is_file():
        return p
    runs = list_runs(log_dir)
    if run == "latest" and runs:
        return runs[-1]
    exact = [r for r in runs if r.name == run or r.stem == run]
    if exact:
        return exact[0]
    partial = [r for r in runs if run in r.name]
    if len(partial) == 1:
        return partial[0]
    if not partial:
        raise LogError(f"no run {run!r} in {log_dir}; `furuta-rt log ls` lists the runs")
    raise LogError(
        f"{run!r} matches {len(partial)} runs in {log_dir}: "
        + ", ".join(r.name for r in partial[:5])
    )


def engagements(recs: np.ndarray) -> List[slice]:
    """The records of each engagement: from its flagged tick up to the next
    engagement (the trip or disarm, and the zero-torque ticks after it,
    belong to the engagement they end)."""
    starts = np.nonzero(recs["flags"] & lib.FR_RECF_ENGAGED)[0].tolist()
    return [slice(a, b) for a, b in zip(starts, starts[1:] + [len(recs)])]


def select_engagement(recs: np.ndarray, n: int) -> np.ndarray:
    """The n-th engagement (1 = first, -1 = last); LogError if there is none."""
    segs = engagements(recs)
    if not segs or n == 0 or not (-len(segs) <= n <= len(segs)):
        raise LogError(
            f"no engagement {n}: this run has {len(segs)} (numbered 1.., or -1 for the last)"
        )
    return recs[segs[n - 1 if n > 0 else n]]


def select(recs: np.ndarray, t_from: Optional[float], t_to: Optional[float]) -> np.ndarray:
    """By trajectory time t, which is 0 on every tick before control engages
    and restarts at 0 at each engagement (see select_engagement)."""
    m = np.ones(len(recs), dtype=bool)
    if t_from is not None:
        m &= recs["t"] >= t_from - 1e-9
    if t_to is not None:
        m &= recs["t"] <= t_to + 1e-9
    return recs[m]


def _names(recs: np.ndarray) -> Tuple[str, ...]:
    names = recs.dtype.names
    assert names is not None, "a structured array of records"
    return names


def write_npz(
    path: Union[str, Path],
    records: np.ndarray,
    cfg: Union[Config, Mapping[str, Any]],
    extra: Optional[Dict[str, Any]] = None,
) -> None:
    """One array per column, plus the config (a Config, or the saved one of a
    log header) and units as JSON in ``meta``."""
    cols = {name: np.ascontiguousarray(records[name]) for name in _names(records)}
    meta = {"config": plain(cfg), "units": {k: UNITS.get(k, "") for k in cols}, **(extra or {})}
    cols["meta"] = np.array(json.dumps(meta, default=json_default))
    np.savez(path, **cols)  # type: ignore[arg-type]  # numpy's stub types savez's kwargs as bool


def read_npz(path: Union[str, Path]) -> Dict[str, Any]:
    with np.load(path) as z:
        out: Dict[str, Any] = {k: z[k] for k in z.files if k != "meta"}
        out["meta"] = json.loads(str(z["meta"]))
    return out


#: the columns of `log ls`, in order (:func:`summary_row`)
SUMMARY_COLUMNS = ("RUN", "STARTED", "CTRL", "RECORDS", "LENGTH", "STATUS")


def summary_row(p: Path) -> Tuple[str, ...]:
    """The :data:`SUMMARY_COLUMNS` of a run for `log ls`; never raises.  The
    file is read block by block: only the count, the first and the last
    tick and the events are kept (a day-long log is not held)."""
    try:
        st = logstream.open_run(p, LogError, NAMES)
        n, first, last, events = 0, 0, 0, []
        for kind, item in st.blocks():
            if kind == KIND_RECORDS:
                if len(item):
                    first = int(item["tick"][0]) if n == 0 else first
                    last = int(item["tick"][-1])
                    n += len(item)
            else:
                events.append(item)
        run = RunLog(st.path, st.header, np.zeros(0, dtype=st.dtype), events, st.truncated_at)
        return _summary_row(p, run, n, last - first + 1)
    except LogError as e:
        return (p.name, "?", "?", "?", "?", f"unreadable: {e}")
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
        return (p.name, "?", "?", "?", "?", f"unreadable: the header lacks {brief_err(e)}")
    except MemoryError:
        return (p.name, "?", "?", "?", "?", "unreadable: not enough memory for one block")


def brief_err(e: BaseException) -> str:
    return f"{type(e).__name__} {str(e)[:60]}"


def _summary_row(p: Path, run: RunLog, n: int, ticks: int) -> Tuple[str, ...]:
    ctrl = run.header.get("config", {}).get("controller", {}).get("kind", "?")
    start = run.header.get("start_time", "?")[:19]
    dur = f"{ticks * run.header['config']['loop']['period_s']:.1f} s" if n else "0 s"
    status = status_of(run)
    trips = [e for e in run.events if e.get("event") == "trip"]
    trip = f", tripped: {trips[0].get('cause')}" if trips else ""
    return (p.name, start, ctrl, str(n), dur, status + trip)


def status_of(run: RunLog) -> str:
    """How complete a run's file is, in words (the STATUS of `log ls`)."""
    if run.complete:
        return "complete"
    if run.truncated_at is not None:
        return f"truncated at byte {run.truncated_at}"
    if run.lost:
        return "incomplete: blocks lost (disk full or too slow)"
    return "incomplete: no stop event (killed, or the disk refused the end)"


def summary_line(p: Path) -> Tuple[str, str]:
    """(name, description) of a run; never raises."""
    row = summary_row(p)
    return row[0], "  ".join(row[1:])


def iter_blocks_for_test(path: Union[str, Path]) -> Iterator[Tuple[int, int, int]]:
    """(offset, kind, payload bytes) of every complete block; for tests."""
    off = logstream.open_run(path, LogError).data_offset
    data = Path(path).read_bytes()
    while off + BLOCK_HDR.size <= len(data):
        magic, kind, n, _ = BLOCK_HDR.unpack(data[off : off + BLOCK_HDR.size])
        if off + BLOCK_HDR.size + n > len(data):
            return
        yield off, kind, n
        off += BLOCK_HDR.size + n
