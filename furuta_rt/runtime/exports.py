"""Exports of run records for analysis tools: CSV, JSON (and JSON lines),
MCAP (Foxglove, PlotJuggler) and MATLAB v5 .mat.

Every export carries, besides the record columns:

* ``t_run`` [s]: time since the run (the loop) started, ``tick * period_s``,
  monotonic over the whole run (``t`` is the trajectory time: 0 until control
  engages, and it restarts at 0 at every engagement);
* ``state_name`` and ``trip_cause_name``: the loop state and the latched
  trip cause decoded (``IDLE``/``ENGAGED``/``TRIPPED``; ``q2_limit`` ...);
* ``rec_flags`` instead of the record's ``flags`` (a column named ``flags``
  collides with pandas' ``DataFrame.flags``).

The CSV starts with ``#`` comment lines: the source, the run's metadata and
each column's unit (read it with ``pandas.read_csv(path, comment="#")``).
MCAP needs the ``mcap`` package and .mat ``scipy`` (the ``[export]`` extra).
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import math
import struct
import tempfile
import zlib
from pathlib import Path
from typing import (
    Any,
    BinaryIO,
    Dict,
    Iterable,
    Iterator,
    List,
    Mapping,
    Optional,
    Sequence,
    Tuple,
    Union,
)

import numpy as np

from furuta_rt import config as cfgmod
from furuta_rt import recschema
from furuta_rt.config.types import Config
from furuta_rt.core import STATE_NAMES, lib, trip_name
from furuta_rt.engine import metrics
from furuta_rt.engine.logs import json_default
from furuta_rt.runtime import client

Meta = Mapping[str, Any]

#: renamed columns (record name -> export name)
RENAME = {"flags": "rec_flags"}

#: each column's unit: the record's fields from the record schema (one
#: description, renamed as exported), then the columns the exports derive
UNITS: Dict[str, str] = {
    **{RENAME.get(n, n): u for n, u in recschema.units().items()},
    "t_run": "s (since the run started, monotonic)",
    "state_name": "loop state: " + ", ".join(s.name for s in recschema.STATES),
    "trip_cause_name": "none, q1_limit, q2_limit, ...",
    "e1": "rad",
    "e2": "rad",
    "e1_measured": "rad",
    "clamped": "1 if tau_cmd was clamped",
    "wake_latency_us": "us",
    "compute_us": "us",
}


def period_of(meta: Meta, default: float = 1e-3) -> float:
    saved = (meta.get("header") or {}).get("config") or meta.get("config") or {}
    try:
        return float(cfgmod.validate(saved).loop.period_s)  # a ConfigError is a ValueError
    except (KeyError, TypeError, ValueError):
        return default


def _names(codes: np.ndarray, table: Mapping[int, str]) -> np.ndarray:
    out = np.empty(len(codes), dtype=object)
    for c in np.unique(codes):
        out[codes == c] = table.get(int(c), str(int(c)))
    return out


def state_names(codes: np.ndarray) -> np.ndarray:
    return _names(codes, STATE_NAMES)


def trip_names(codes: np.ndarray) -> np.ndarray:
    return _names(codes, {int(c): trip_name(int(c)) for c in np.unique(codes)})


def columns(recs: np.ndarray, period_s: float) -> Dict[str, np.ndarray]:
    """The export's columns, in order: the record's (renamed), then t_run,
    state_name, trip_cause_name."""
    cols: Dict[str, np.ndarray] = {RENAME.get(n, n): recs[n] for n in recs.dtype.names or ()}
    cols["t_run"] = recs["tick"].astype(np.float64) * period_s
    cols["state_name"] = state_names(recs["state"])
    cols["trip_cause_name"] = trip_names(recs["trip_cause"])
    return cols


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _meta_lines(meta: Meta) -> List[str]:
    hdr = meta.get("header") or {}
    cfg = hdr.get("config") or {}
    lines = ["furuta-rt run records"]
    if meta.get("source"):
        lines.append(f"source: {meta['source']}")
    if hdr.get("start_time"):
        lines.append(f"start_time: {hdr['start_time']}")
    if cfg:
        ref = cfg.get("reference", {})
        lines.append(
            f"controller: {cfg.get('controller', {}).get('kind')}; backend: "
            f"{cfg.get('backend', {}).get('kind')}; "
            f"period_s: {cfg.get('loop', {}).get('period_s')}; "
            f"reference: {ref.get('shape')} amplitude_rad {ref.get('amplitude_rad')} "
            f"omega_rad_s {ref.get('omega_rad_s')}; window_s: "
            f"{cfg.get('experiment', {}).get('window_s')}"
        )
    if hdr.get("versions"):
        lines.append("versions: " + ", ".join(f"{k} {v}" for k, v in hdr["versions"].items()))
    for ev in meta.get("events") or []:
        if ev.get("event") in ("engage", "trip", "set", "stop", "log_dropped"):
            what = {k: v for k, v in ev.items() if k not in ("event", "wall_time")}
            lines.append(f"event {ev['event']}: {json.dumps(what, default=str)}")
    if meta.get("lost"):
        lines.append(f"lost: {meta['lost']} records overwritten before they were read")
    return lines


def csv_header(names: Sequence[str], meta: Meta) -> str:
    out = [f"# {ln}" for ln in _meta_lines(meta)]
    out.append("# units: " + "; ".join(f"{n} [{UNITS.get(n, '')}]" for n in names))
    out.append(",".join(names))
    return "\n".join(out) + "\n"


def csv_rows(recs: np.ndarray, period_s: float) -> Iterator[str]:
    cols = columns(recs, period_s)
    lists = [c.tolist() for c in cols.values()]
    for row in zip(*lists):
        yield ",".join(_fmt(v) for v in row) + "\n"


def export_names(recs_dtype: np.dtype) -> List[str]:
    return [RENAME.get(n, n) for n in recs_dtype.names or ()] + [
        "t_run",
        "state_name",
        "trip_cause_name",
    ]


def to_csv(recs: np.ndarray, out: io.TextIOBase, meta: Optional[Meta] = None) -> None:
    meta = meta or {}
    out.write(csv_header(export_names(recs.dtype), meta))
    for line in csv_rows(recs, period_of(meta)):
        out.write(line)


def _json_safe(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def json_lines(recs: np.ndarray, period_s: float) -> Iterator[str]:
    """One JSON object per record (NaN as null)."""
    cols = columns(recs, period_s)
    names = list(cols)
    lists = [c.tolist() for c in cols.values()]
    for row in zip(*lists):
        yield json.dumps({n: _json_safe(v) for n, v in zip(names, row)}) + "\n"


def to_json(recs: np.ndarray, meta: Meta, out: io.TextIOBase) -> None:

    cols = columns(recs, period_of(meta))
    body = {
        **meta,
        "units": {n: UNITS.get(n, "") for n in cols},
        "columns": {n: [_json_safe(v) for v in c.tolist()] for n, c in cols.items()},
    }
    json.dump(body, out, default=json_default, allow_nan=False)
    out.write("\n")


# ---- MATLAB ----------------------------------------------------------------------------

#: the zlib-compressed element of MAT v5 (its tag: this type, then the byte count)
MI_COMPRESSED = 15
#: a MAT v5 file's header is 128 bytes
MAT_HEADER_BYTES = 128


def mat_columns(
    recs: np.ndarray, period_s: float, measured: Optional[bool] = None
) -> Dict[str, np.ndarray]:
    """The .mat's variables but ``meta``, 1-D, in order: :func:`columns`,
    then e1 (true q1 in simulation, else measured: ``measured`` decides for
    a part of a run, as :func:`metrics.errors` would for the whole) and
    e1_measured."""
    cols = dict(columns(recs, period_s))
    cols["e1"] = metrics.errors(recs, measured)[0]
    cols["e1_measured"] = recs["qd1"] - recs["q1_m"]
    return cols


def mat_names(recs_dtype: np.dtype) -> List[str]:
    return export_names(recs_dtype) + ["e1", "e1_measured"]


def write_mat(path: Union[str, Path], recs: np.ndarray, meta: Meta) -> None:
    """MATLAB v5 of records in memory (see :func:`write_mat_columns`)."""
    cols = mat_columns(recs, period_of(meta))
    write_mat_columns(path, cols.items(), list(cols), meta)


def write_mat_columns(
    path: Union[str, Path],
    columns_: Iterable[Tuple[str, np.ndarray]],
    names: Sequence[str],
    meta: Meta,
) -> None:
    """MATLAB v5, compressed: one variable per column (the npz's values,
    same names but ``rec_flags``), t_run, e1, state_name and
    trip_cause_name as cell arrays of strings, and ``meta`` (units as a
    struct, the config, the header and the events as JSON text).

    ``columns_`` gives (name, 1-D array) pairs, one column at a time: each
    is written and let go before the next is asked for.  savemat would
    compress a variable in memory (its serialisation, a cell array of 1.2 M
    strings about 77 MB, then compressed): here each is serialised by
    scipy.io.savemat, uncompressed, into an unnamed temporary file beside
    ``path`` and deflated from there into the file in 1 MiB pieces, as the
    compressed element savemat writes (tag ``miCOMPRESSED`` and byte count,
    then the zlib stream)."""
    import scipy.io

    out = Path(path)
    with open(out, "wb") as f:
        scipy.io.savemat(f, {}, format="5")  # at offset 0: the file's header only
        for name, col in columns_:
            if col.dtype == object:
                var = np.array(col.tolist(), dtype=object).reshape(-1, 1)
            else:
                var = np.ascontiguousarray(col).reshape(-1, 1)
            del col
            _put_compressed(f, name, var, out.parent)
            del var
        hdr = meta.get("header") or {}
        mvar = {
            "units": {n: UNITS.get(n, "") for n in names},
            "config_json": json.dumps(
                hdr.get("config") or meta.get("config") or {}, default=json_default
            ),
            "header_json": json.dumps(
                {k: v for k, v in hdr.items() if k != "config"}, default=json_default
            ),
            "events_json": json.dumps(meta.get("events") or [], default=json_default),
            "source": str(meta.get("source", "")),
            "period_s": period_of(meta),
        }
        _put_compressed(f, "meta", mvar, out.parent)


def _put_compressed(f: BinaryIO, name: str, value: Any, spool: Path) -> None:
    import scipy.io

    with tempfile.TemporaryFile(dir=spool) as raw:
        # a file of one variable: its header (128 bytes), then the variable's element
        scipy.io.savemat(raw, {name: value}, format="5", do_compression=False, oned_as="column")
        raw.seek(MAT_HEADER_BYTES)
        at = f.tell()
        f.write(bytes(8))  # the tag, once its byte count is known
        z, n = zlib.compressobj(), 0
        while block := raw.read(1 << 20):
            part = z.compress(block)
            f.write(part)
            n += len(part)
        part = z.flush()
        f.write(part)
        n += len(part)
        end = f.tell()
        f.seek(at)
        f.write(struct.pack("=II", MI_COMPRESSED, n))  # native order, as savemat's header says
        f.seek(end)


# ---- MCAP ------------------------------------------------------------------------------

#: one channel per signal group: (topic, title, [fields]); each field's unit is UNITS'
MCAP_GROUPS: List[tuple] = [
    ("/arm", "furuta_rt.Arm", ["q1", "q1_m", "qd1", "dqd1", "ddqd1", "dq1_est", "e1"]),
    ("/pendulum", "furuta_rt.Pendulum", ["q2", "q2_m", "dq2_est", "e2"]),
    ("/torque", "furuta_rt.Torque", ["tau", "tau_cmd", "y", "clamped"]),
    (
        "/loop",
        "furuta_rt.Loop",
        [
            "tick",
            "t",
            "t_run",
            "wake_latency_us",
            "compute_us",
            "overruns",
            "state",
            "state_name",
            "trip_cause",
            "trip_cause_name",
            "rec_flags",
        ],
    ),
]


#: the /events channel's schema (the MCAP file's and the live stream's)
EVENT_SCHEMA = json.dumps(
    {
        "title": "furuta_rt.Event",
        "type": "object",
        "properties": {"event": {"type": "string"}, "wall_time": {"type": "string"}},
    }
).encode()


def mcap_schema(title: str, fields: Sequence[str], values: Mapping[str, np.ndarray]) -> bytes:
    """One channel's JSON schema: each field's type from its column, its unit
    (:data:`UNITS`) in its description (the MCAP file's and the live stream's)."""
    props = {}
    for name in fields:
        unit = UNITS.get(name, "")
        kind = values[name].dtype.kind
        typ = "string" if kind == "O" else ("integer" if kind in "iu" else "number")
        props[name] = {
            "type": typ if typ != "number" else ["number", "null"],
            "description": f"[{unit}]" if unit else name,
            "title": name,
        }
    return json.dumps({"title": title, "type": "object", "properties": props}).encode()


def mcap_metadata(fields: Sequence[str]) -> Dict[str, str]:
    """One channel's metadata: its fields' units as JSON."""
    return {"units": json.dumps({n: UNITS.get(n, "") for n in fields})}


def _start_ns(meta: Meta) -> int:
    st = (meta.get("header") or {}).get("start_time")
    try:
        return int(_dt.datetime.fromisoformat(st).timestamp() * 1e9) if st else 0
    except ValueError:
        return 0


def mcap_values(
    recs: np.ndarray, period: float, measured: Optional[bool] = None
) -> Dict[str, np.ndarray]:
    """Every field of :data:`MCAP_GROUPS`, by name (the MCAP file's and the
    live Foxglove stream's, furuta_rt.runtime.foxglove_live).  e1, e2: the
    true positions in simulation, else the measured (``measured`` decides
    for a part of a run, as :func:`metrics.errors` would for the whole)."""
    vals: Dict[str, np.ndarray] = dict(columns(recs, period))
    vals["e1"], vals["e2"] = metrics.errors(recs, measured)
    vals["clamped"] = (recs["flags"] & lib.FR_RECF_CLAMPED).astype(np.int64)
    vals["wake_latency_us"] = recs["wake_latency_ns"] / 1e3
    vals["compute_us"] = recs["compute_ns"] / 1e3
    return vals


def write_mcap(path: Union[str, Path], recs: np.ndarray, meta: Meta) -> None:
    """MCAP of records in memory (see :func:`write_mcap_chunks`)."""
    write_mcap_chunks(path, [recs], recs.dtype, meta)


def write_mcap_chunks(
    path: Union[str, Path],
    chunks: Iterable[np.ndarray],
    dtype: np.dtype,
    meta: Meta,
    measured: Optional[bool] = None,
) -> int:
    """MCAP with JSON-schema channels (one per signal group: /arm,
    /pendulum, /torque, /loop; and /events), each field's unit in its schema
    description, the units and the config as metadata records.  Message
    time: the run's start time plus t_run; sequence: the record's index.

    The records come in ``chunks`` (of ``dtype``), each written, message by
    message, before the next is read: the writer holds one MCAP chunk
    (1 MiB) and its index.  Returns the number of records."""
    from mcap.writer import CompressionType, Writer

    period = period_of(meta)
    t0 = _start_ns(meta)
    kinds = mcap_values(np.zeros(0, dtype=dtype), period)  # the schemas' types
    n = 0
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="furuta-rt")
        chans = []
        for topic, title, fields in MCAP_GROUPS:
            sid = w.register_schema(title, "jsonschema", mcap_schema(title, fields, kinds))
            chans.append((w.register_channel(topic, "json", sid, mcap_metadata(fields)), fields))
        for recs in chunks:
            vals = mcap_values(recs, period, measured)
            t_ns = np.round(recs["tick"].astype(np.float64) * period * 1e9)
            times = (t0 + t_ns).astype(np.int64).tolist()
            for cid, names in chans:
                cols = [(name, vals[name].tolist()) for name in names]
                for i, t in enumerate(times):
                    msg = {name: _json_safe(v[i]) for name, v in cols}
                    w.add_message(cid, t, json.dumps(msg).encode(), t, sequence=n + i)
            n += len(times)
        ev_schema = w.register_schema("furuta_rt.Event", "jsonschema", EVENT_SCHEMA)
        ev_chan = w.register_channel("/events", "json", ev_schema)
        for i, ev in enumerate(meta.get("events") or []):
            try:
                t = int(_dt.datetime.fromisoformat(ev["wall_time"]).timestamp() * 1e9)
            except (KeyError, TypeError, ValueError):
                t = t0
            w.add_message(ev_chan, t, json.dumps(ev, default=json_default).encode(), t, sequence=i)
        w.add_metadata("units", {n: UNITS.get(n, "") for _, _, fs in MCAP_GROUPS for n in fs})
        hdr = meta.get("header") or {}
        w.add_metadata(
            "run",
            {
                "source": str(meta.get("source", "")),
                "start_time": str(hdr.get("start_time", "")),
                "period_s": repr(period),
                "config": json.dumps(hdr.get("config") or {}, default=json_default),
            },
        )
        w.finish()
    return n


# ---- live: follow the ring ---------------------------------------------------------


def follow(
    cfg: Config,
    fmt: str,
    out: Any,
    poll_s: float = 0.02,
    warn: Any = None,
    max_s: Optional[float] = None,
    stop: Any = None,
) -> int:
    """Stream the running daemon's records as they arrive (CSV rows or JSON
    lines), observing its ring read-only, until interrupted or the daemon
    stops.  Each poll's rows are written and flushed at once (every
    ``poll_s``), so a row leaves within about poll_s of its tick; ``stop()``
    true ends it at the next poll.  Returns the number of records lost to
    overwrite (the reader was too slow)."""
    import time

    name = client.status(cfg)["ring"]
    ring = client.observe_ring(cfg, name)  # the daemon's, as live_records checks
    period = float(cfg.loop.period_s)
    meta = {"source": f"live ring {name}", "config": cfg.to_dict()}
    if fmt == "csv":
        header = {**meta, "header": {"config": cfg.to_dict()}}
        out.write(csv_header(export_names(ring._slots.dtype), header))
        out.flush()
    seen = max(0, ring.write_count - 1)
    lost_total = 0
    idle_since = time.monotonic()
    end = None if max_s is None else time.monotonic() + max_s
    while (end is None or time.monotonic() < end) and not (stop is not None and stop()):
        time.sleep(poll_s)
        recs, seen, lost = ring.peek_since(seen)
        if lost:
            lost_total += lost
            if warn:
                warn(f"{lost} records were overwritten before they could be read")
        if len(recs):
            idle_since = time.monotonic()
            rows = csv_rows(recs, period) if fmt == "csv" else json_lines(recs, period)
            out.write("".join(rows))
            out.flush()
        elif time.monotonic() - idle_since > 2.0:
            try:  # nothing for 2 s: is the daemon still there?
                client.status(cfg)
                idle_since = time.monotonic()
            except client.ClientError:
                break
    return lost_total
