"""The runs of a log directory and one run: metadata, records, indexes
(the package docstring and docs/data.md describe the API)."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from furuta_rt.engine import logs
from furuta_rt.runtime import timing

if TYPE_CHECKING:  # pandas is optional (the [data] extra)
    import pandas as pd

PathLike = Union[str, Path]


class DataError(logs.LogError):
    """A directory, run or engagement that cannot be read; says what to do."""


@dataclass
class RunInfo:
    """One run's metadata, as :func:`runs` lists it.  ``error`` is set (and
    most fields empty) when the file cannot be read."""

    name: str
    path: str
    start_time: str = ""
    controller: str = ""
    records: int = 0
    duration_s: float = 0.0
    status: str = ""  # complete, truncated at byte N, incomplete: ...
    end_state: str = ""  # the loop state of the last record: DISARMED, ENGAGED, TRIPPED
    trip_cause: Optional[str] = None
    engagements: int = 0
    sha256: str = ""  # of the run file
    config_sha256: str = ""  # of the config as logged (canonical JSON)
    config: Dict[str, Any] = field(default_factory=dict)
    indexes: List[Dict[str, Any]] = field(default_factory=list)  # per engagement
    error: Optional[str] = None

    def to_dict(self) -> Dict[str, Any]:
        return asdict(self)

    def row(self) -> Tuple[str, ...]:
        """The :data:`~furuta_rt.engine.logs.SUMMARY_COLUMNS` of `log ls`."""
        if self.error is not None:
            return (self.name, "?", "?", "?", "?", f"unreadable: {self.error}")
        trip = f", tripped: {self.trip_cause}" if self.trip_cause else ""
        return (
            self.name,
            self.start_time[:19] or "?",
            self.controller,
            str(self.records),
            f"{self.duration_s:.1f} s" if self.records else "0 s",
            self.status + trip,
        )


class Run:
    """One run file, read whole (a truncated one up to its last complete
    block: :attr:`truncated_at`)."""

    def __init__(self, log: logs.RunLog, digest: str = "") -> None:
        self.log = log
        self._sha256 = digest

    # -- metadata ------------------------------------------------------------------
    path = property(lambda self: self.log.path)
    name = property(lambda self: self.log.path.stem)
    header = property(lambda self: self.log.header)
    events = property(lambda self: self.log.events)
    records = property(lambda self: self.log.records)
    truncated_at = property(lambda self: self.log.truncated_at)

    @property
    def config(self) -> Dict[str, Any]:
        cfg = self.header.get("config")
        return cfg if isinstance(cfg, dict) else {}

    @property
    def controller(self) -> str:
        return str(self.config.get("controller", {}).get("kind", "?"))

    @property
    def period_s(self) -> float:
        return float(self.config.get("loop", {}).get("period_s", 1e-3))

    @property
    def sha256(self) -> str:
        if not self._sha256:
            self._sha256 = _file_sha256(self.path)
        return self._sha256

    @property
    def config_sha256(self) -> str:
        body = json.dumps(self.config, sort_keys=True, default=logs.json_default)
        return hashlib.sha256(body.encode()).hexdigest()

    @property
    def status(self) -> str:
        return logs.status_of(self.log)

    @property
    def end_state(self) -> str:
        from furuta_rt.runtime.exports import state_names

        return str(state_names(self.records["state"][-1:])[0]) if len(self.records) else "none"

    @property
    def trip_cause(self) -> Optional[str]:
        trips = [e for e in self.events if e.get("event") == "trip"]
        if trips:
            return str(trips[0].get("cause"))
        codes = self.records["trip_cause"][self.records["trip_cause"] != 0]
        if len(codes):
            from furuta_rt.core import trip_name

            return trip_name(int(codes[0]))
        return None

    @property
    def n_engagements(self) -> int:
        return len(logs.engagements(self.records))

    @property
    def timing(self) -> Dict[str, Any]:
        """The loop's histograms (its stop event), or those of the records
        (``timing_source`` says which)."""
        return timing.of_run(self.events, self.records)[0]

    @property
    def timing_source(self) -> str:
        return timing.of_run(self.events, self.records)[1]

    def indexes(self, window: Optional[Sequence[float]] = None) -> List[Dict[str, Any]]:
        """The paper's indexes per engagement (``log summary``'s rows)."""
        from furuta_rt.study import logstudy

        try:
            return logstudy.summary_rows(logstudy.engagements(self.log, window))
        except (KeyError, TypeError, ValueError) as e:
            raise DataError(f"{self.path}: no indexes ({e!r} missing in its config)") from None

    def info(self, with_indexes: bool = True) -> RunInfo:
        r = self.records
        dur = float((r["tick"][-1] - r["tick"][0] + 1) * self.period_s) if len(r) else 0.0
        ix: List[Dict[str, Any]] = []
        if with_indexes:
            try:
                ix = self.indexes()
            except logs.LogError:
                ix = []
        return RunInfo(
            name=self.path.name,
            path=str(self.path),
            start_time=str(self.header.get("start_time", "")),
            controller=self.controller,
            records=len(r),
            duration_s=dur,
            status=self.status,
            end_state=self.end_state,
            trip_cause=self.trip_cause,
            engagements=self.n_engagements,
            sha256=self.sha256,
            config_sha256=self.config_sha256,
            config=self.config,
            indexes=ix,
        )

    # -- the records ---------------------------------------------------------------
    def select(self, engagement: Optional[int] = None) -> np.ndarray:
        """The records, or those of one engagement (1 = first, -1 = last)."""
        if engagement is None:
            return self.records
        try:
            return logs.select_engagement(self.records, int(engagement))
        except logs.LogError as e:
            raise DataError(f"{self.path.name}: {e}") from None

    def to_dataframe(self, engagement: Optional[int] = None) -> pd.DataFrame:
        """The records (or one engagement's) as a DataFrame; see docs/data.md."""
        from furuta_rt.data.frame import to_dataframe  # pandas, imported only here

        return to_dataframe(self, engagement)

    def __repr__(self) -> str:
        return f"<Run {self.path.name}: {self.controller}, {len(self.records)} records>"


def _file_sha256(p: Path) -> str:
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _directory(directory: PathLike) -> Path:
    d = Path(directory).expanduser()
    if not d.exists():
        raise DataError(f"{d}: no such log directory (a run writes one: `furuta-rt run`)")
    if not d.is_dir():
        raise DataError(
            f"{d}: not a log directory (a file); give the directory holding the *.frlog runs"
        )
    return d


def runs(directory: PathLike, indexes: bool = True) -> List[RunInfo]:
    """The runs of a log directory, oldest first, each with its metadata
    (and the paper's indexes per engagement unless ``indexes=False``).  A
    run that cannot be read is listed with ``error`` set."""
    d = _directory(directory)
    out = []
    for p in logs.list_runs(d):
        try:
            out.append(read(p).info(with_indexes=indexes))
        except logs.LogError as e:
            out.append(RunInfo(name=p.name, path=str(p), status=f"unreadable: {e}", error=str(e)))
    return out


def read(path: PathLike) -> Run:
    """One run file by path."""
    try:
        return Run(logs.read_run(path))
    except DataError:
        raise
    except logs.LogError as e:
        raise DataError(str(e)) from None


def open_run(path_or_name: PathLike, directory: Optional[PathLike] = None) -> Run:
    """A run by path, or by name (as ``log ls`` shows it, a unique part of it,
    or ``latest``) in ``directory`` (default: the default log directory)."""
    p = Path(path_or_name).expanduser()
    if p.is_file():
        return read(p)
    if directory is None:
        from furuta_rt import config as cfgmod
        from furuta_rt.runtime import dirs

        directory = dirs.log_dir(cfgmod.defaults())
    d = _directory(directory)
    try:
        return read(logs.find_run(d, str(path_or_name)))
    except DataError:
        raise
    except logs.LogError as e:
        raise DataError(str(e)) from None


def compare(
    runs_: Sequence[Union[PathLike, Run]],
    engagement: int = 1,
    window: Optional[Sequence[float]] = None,
    directory: Optional[PathLike] = None,
) -> pd.DataFrame:
    """One row per run (its ``engagement``-th engagement): the paper's
    indexes with the run's controller, end and metadata, as one table."""
    import pandas as pd

    rows = []
    for r in runs_:
        run = r if isinstance(r, Run) else open_run(r, directory)
        ix = run.indexes(window)
        if not ix:
            raise DataError(f"{run.path.name}: control never engaged in this run")
        if engagement == 0 or not -len(ix) <= engagement <= len(ix):
            raise DataError(
                f"{run.path.name}: no engagement {engagement}: this run has {len(ix)} "
                "(numbered 1.., or -1 for the last)"
            )
        row = dict(ix[engagement - 1 if engagement > 0 else engagement])
        for k in ("iae_fit", "ise_fit"):
            fit = row.pop(k, None) or {}
            for m, v in fit.items():
                row[f"{k}_{m}"] = v
        row["window"] = tuple(row.get("window") or ())
        row.update(
            run=run.name, sha256=run.sha256, config_sha256=run.config_sha256, status=run.status
        )
        rows.append(row)
    df = pd.DataFrame(rows).set_index("run")
    df.attrs["units"] = _INDEX_UNITS
    return df


_INDEX_UNITS = {
    "mav_e": "rad",
    "rms_e": "rad",
    "rms_tau": "N*m",
    "iae": "rad*s",
    "ise": "rad^2*s",
    "iae_fit_m": "rad",
    "iae_fit_b": "rad*s",
    "ise_fit_m": "rad^2",
    "ise_fit_b": "rad^2*s",
    "engaged_s": "s",
}
