"""A run's records as a pandas DataFrame (docs/data.md).

Columns: the export columns of :func:`furuta_rt.runtime.exports.columns`
(the record's, ``flags`` as ``rec_flags``, ``t_run``, ``state_name``,
``trip_cause_name``), the tracking errors ``e1``/``e2``, one boolean column
per flag bit (:data:`furuta_rt.data.FLAGS`), the ``mode`` (what the loop did
that tick), the ``engagement`` number (0 before the first) and the wake
latency and compute time in µs.  Index: ``tick``.  ``attrs``: ``units`` (a
unit per column) and the run's metadata.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, Optional, Tuple

import numpy as np

from furuta_rt import recschema
from furuta_rt.core import lib
from furuta_rt.engine import logs, metrics
from furuta_rt.runtime import exports

if TYPE_CHECKING:
    import pandas as pd

#: readable column names of a few flag bits (the others: the flag's name, lower case)
_FLAG_COLUMNS = {"PARAMS": "params_applied", "SWINGUP": "swing_up", "LETDOWN": "let_down"}

#: the record's flag bits (furuta_rt.recschema), decoded into one boolean
#: column each: (column, FR_RECF_ constant)
FLAGS: Tuple[Tuple[str, str], ...] = tuple(
    (_FLAG_COLUMNS.get(f.name, f.name.lower()), f"FR_RECF_{f.name}") for f in recschema.FLAGS
)


#: the mode of a tick: control off (its state), or which law ran
MODES = ("disarmed", "tripped", "control", "swing_up", "let_down")

#: the units of the frame's own columns (the others: the exports', from the record schema)
EXTRA_UNITS = {
    "engagement": "engagement number (1..; 0 before the first)",
    "mode": "what ran this tick: " + ", ".join(MODES),
}


def _need_pandas() -> Any:
    try:
        import pandas
    except ImportError:
        raise ImportError(
            "to_dataframe needs pandas: pip install 'furuta-rt[data]'", name="pandas"
        ) from None
    return pandas


def modes(recs: np.ndarray) -> np.ndarray:
    """The mode of each record (an index into :data:`MODES`)."""
    flags = recs["flags"]
    m = np.full(len(recs), MODES.index("disarmed"), dtype=np.int8)
    m[recs["state"] == lib.FR_STATE_TRIPPED] = MODES.index("tripped")
    engaged = recs["state"] == lib.FR_STATE_ENGAGED
    m[engaged] = MODES.index("control")
    m[engaged & (flags & lib.FR_RECF_SWINGUP != 0)] = MODES.index("swing_up")
    m[engaged & (flags & lib.FR_RECF_LETDOWN != 0)] = MODES.index("let_down")
    return m


def engagement_numbers(recs: np.ndarray) -> np.ndarray:
    """The engagement each record belongs to (as logs.engagements cuts them)."""
    return np.cumsum((recs["flags"] & lib.FR_RECF_ENGAGED) != 0).astype(np.int32)


def to_dataframe(run: Any, engagement: Optional[int] = None) -> pd.DataFrame:
    """A :class:`furuta_rt.data.runs.Run`'s records as a DataFrame."""
    pd = _need_pandas()
    recs = run.select(engagement)  # DataError for an engagement the run does not have
    if engagement is None:
        number = engagement_numbers(recs)
    else:
        k = engagement if engagement > 0 else run.n_engagements + 1 + engagement
        number = np.full(len(recs), k, dtype=np.int32)
    cols: Dict[str, Any] = dict(exports.columns(recs, run.period_s))
    cols["e1"], cols["e2"] = metrics.errors(recs)
    cols["wake_latency_us"] = recs["wake_latency_ns"] / 1e3
    cols["compute_us"] = recs["compute_ns"] / 1e3
    cols["engagement"] = number
    cols["mode"] = pd.Categorical.from_codes(modes(recs), categories=list(MODES))
    cols["state_name"] = pd.Categorical(cols["state_name"])
    cols["trip_cause_name"] = pd.Categorical(cols["trip_cause_name"])
    for name, const in FLAGS:
        cols[name] = (recs["flags"] & getattr(lib, const)) != 0
    df = pd.DataFrame(cols)
    df = df.set_index("tick", drop=False)
    df.index.name = "tick"
    units = {k: exports.UNITS.get(k, "") for k in df.columns}
    units.update({k: v for k, v in EXTRA_UNITS.items() if k in units})
    units.update({name: f"bool ({const})" for name, const in FLAGS})
    meta: Dict[str, Any] = {
        "run": run.name,
        "path": str(run.path),
        "start_time": run.header.get("start_time", ""),
        "controller": run.controller,
        "period_s": run.period_s,
        "sha256": run.sha256,
        "config_sha256": run.config_sha256,
        "config": run.config,
        "status": run.status,
        "end_state": run.end_state,
        "trip_cause": run.trip_cause,
        "engagements": run.n_engagements,
        "engagement": engagement,
        "versions": run.header.get("versions", {}),
    }
    if engagement is not None:
        try:
            ix = run.indexes()
            meta["indexes"] = ix[engagement - 1 if engagement > 0 else engagement]
        except (logs.LogError, IndexError):
            pass
    df.attrs.update(units=units, **meta)
    return df
