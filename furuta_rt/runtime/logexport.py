"""Exports of a run log without holding it (issue 21, item 13).

A day-long daemon log is hundreds of MB of records; converted whole to
Python values for csv or json it took ten times that.  Here the records
are read block by block (:mod:`furuta_rt.engine.logstream`), selected
(``--engagement``, ``--from``/``--to``) as they pass and written in chunks
of :data:`CHUNK` records:

* csv: one pass, rows as they come;
* json: the same document as :func:`exports.to_json` (one object, the
  columns as lists), written one column at a time, a pass over the file
  per column, so only a chunk of one column is ever held as Python values;
* npz: one column at a time (a pass each) into the zip, never the whole
  record array and its copies at once;
* mat: one column at a time (a pass each), each variable written and
  compressed through a temporary file before the next column is read
  (:func:`exports.write_mat_columns`);
* mcap: one pass, the records fed to the MCAP writer chunk by chunk, a
  message at a time (:func:`exports.write_mcap_chunks`).

The engagement is found by a first pass over the flags only.  e1 and e2
(mat, mcap) use the true positions unless the selection has none (a
hardware run): that is decided over the whole selection
(:meth:`Selection.measured`), as for the whole array, never chunk by chunk.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple, Union

import numpy as np

from furuta_rt.core import lib
from furuta_rt.engine import logs, logstream
from furuta_rt.runtime import exports

Meta = Dict[str, Any]
#: records converted to Python values at a time
CHUNK = 8192


class Selection:
    """Which records of a run an export takes: the n-th engagement (found
    from the flags, as :func:`logs.engagements` does), then the t window."""

    def __init__(
        self,
        stream: logstream.RunStream,
        engagement: Optional[int],
        t_from: Optional[float],
        t_to: Optional[float],
    ) -> None:
        self.stream = stream
        self.t_from, self.t_to = t_from, t_to
        self.events: List[Dict[str, Any]] = []
        starts: List[int] = []
        n = 0
        for kind, item in stream.blocks():
            if kind == logs.KIND_RECORDS:
                starts += (np.nonzero(item["flags"] & lib.FR_RECF_ENGAGED)[0] + n).tolist()
                n += len(item)
            else:
                self.events.append(item)
        self.n_records = n
        self.n_engagements = len(starts)
        self.range: Tuple[int, int] = (0, n)
        if engagement is not None:
            if not starts or engagement == 0 or not -len(starts) <= engagement <= len(starts):
                raise logs.LogError(
                    f"no engagement {engagement}: this run has {len(starts)} "
                    "(numbered 1.., or -1 for the last)"
                )
            i = engagement - 1 if engagement > 0 else len(starts) + engagement
            self.range = (starts[i], starts[i + 1] if i + 1 < len(starts) else n)

    def chunks(self) -> Iterator[np.ndarray]:
        """The selected records, in chunks of at most CHUNK."""
        a, b = self.range
        n = 0
        for kind, item in self.stream.blocks():
            if kind != logs.KIND_RECORDS:
                continue
            lo, hi = max(a - n, 0), min(b - n, len(item))
            n += len(item)
            if lo >= hi:
                continue
            part = logs.select(item[lo:hi], self.t_from, self.t_to)
            for i in range(0, len(part), CHUNK):
                yield part[i : i + CHUNK]

    def measured(self) -> bool:
        """True when the selected records have no true positions (on
        hardware they are NaN): ``metrics.uses_measured`` of them all."""
        seen = False
        for c in self.chunks():
            if not np.isnan(c["q1"]).all():
                return False
            seen = seen or len(c) > 0
        return seen


def write_csv(sel: Selection, out: io.TextIOBase, meta: Meta) -> int:
    out.write(exports.csv_header(exports.export_names(sel.stream.dtype), meta))
    period, n = exports.period_of(meta), 0
    for c in sel.chunks():
        out.write("".join(exports.csv_rows(c, period)))
        n += len(c)
    return n


def write_json(sel: Selection, out: io.TextIOBase, meta: Meta) -> int:
    """What exports.to_json writes, a column at a time."""
    period = exports.period_of(meta)
    names = exports.export_names(sel.stream.dtype)
    head = json.dumps(
        {**meta, "units": {n: exports.UNITS.get(n, "") for n in names}},
        default=logs.json_default,
        allow_nan=False,
    )
    out.write(head[:-1] + ', "columns": {')
    n = 0
    for k, name in enumerate(names):
        out.write(("" if k == 0 else ", ") + json.dumps(name) + ": [")
        first, n = True, 0
        for c in sel.chunks():
            col = exports.columns(c, period)[name]
            vals = [exports._json_safe(v) for v in col.tolist()]
            text = json.dumps(vals, allow_nan=False)[1:-1]
            if text:
                out.write(("" if first else ", ") + text)
                first = False
            n += len(c)
        out.write("]")
    out.write("}}\n")
    return n


def write_npz(sel: Selection, path: Union[str, Path], cfg: Any, extra: Meta) -> int:
    """What logs.write_npz writes (one array per column and ``meta``), a
    column at a time."""
    names = sel.stream.dtype.names or ()
    n = 0
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED, allowZip64=True) as z:
        for name in names:
            parts = [np.ascontiguousarray(c[name]) for c in sel.chunks()]
            col = np.concatenate(parts) if parts else np.zeros(0, sel.stream.dtype[name])
            del parts
            n = len(col)
            with z.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, col, allow_pickle=False)
            del col
        meta = {"config": cfg, "units": {k: logs.UNITS.get(k, "") for k in names}, **extra}
        with z.open("meta.npy", "w") as f:
            np.lib.format.write_array(
                f, np.array(json.dumps(meta, default=logs.json_default)), allow_pickle=False
            )
    return n


def write_mat(sel: Selection, path: Union[str, Path], meta: Meta) -> int:
    """What exports.write_mat writes, a column at a time (a pass each)."""
    period, measured = exports.period_of(meta), sel.measured()
    names = exports.mat_names(sel.stream.dtype)
    empty = exports.mat_columns(np.zeros(0, sel.stream.dtype), period, measured)
    n = 0

    def one_by_one() -> Iterator[Tuple[str, np.ndarray]]:
        nonlocal n
        for name in names:
            parts = [empty[name]]
            # copies: a record column is a view that would keep its whole block
            parts += [exports.mat_columns(c, period, measured)[name].copy() for c in sel.chunks()]
            col = np.concatenate(parts)
            del parts
            n = len(col)
            yield name, col
            del col  # before the next column is read

    exports.write_mat_columns(path, one_by_one(), names, meta)
    return n


def write_mcap(sel: Selection, path: Union[str, Path], meta: Meta) -> int:
    """What exports.write_mcap writes, in one pass, chunk by chunk."""
    return exports.write_mcap_chunks(path, sel.chunks(), sel.stream.dtype, meta, sel.measured())
