"""Runs as data: list the runs of a log directory with their metadata, open
one, and get it (or one engagement of it) as a pandas DataFrame.

    >>> from furuta_rt import data
    >>> for info in data.runs("~/.local/state/furuta-rt/logs"):
    ...     print(info.name, info.controller, info.end_state, info.trip_cause)
    >>> run = data.open_run("latest", directory="...")
    >>> df = run.to_dataframe(engagement=1)      # pandas: the [data] extra
    >>> df.attrs["units"]["tau"]                 # 'N*m'
    >>> data.compare(["run-a", "run-b"], directory="...")   # one row per run

This is a thin layer over the one reader of run files,
:mod:`furuta_rt.engine.logs` (and the export columns of
:mod:`furuta_rt.runtime.exports`, the indexes of
:mod:`furuta_rt.study.logstudy`); ``furuta-rt log`` goes through here too.
The DataFrame is documented in docs/data.md.  Bad input raises
:class:`DataError` (a :class:`~furuta_rt.engine.logs.LogError`) naming the
file or directory and what to do; :func:`runs` never raises for one bad run:
its :class:`RunInfo` carries the error and the other runs stay readable.
"""

from furuta_rt.data.frame import FLAGS, MODES
from furuta_rt.data.runs import DataError, Run, RunInfo, compare, open_run, read, runs

__all__ = ["DataError", "Run", "RunInfo", "runs", "open_run", "read", "compare", "FLAGS", "MODES"]
