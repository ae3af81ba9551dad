"""``furuta-rt run`` in real time: the configured experiment through the
supervisor (as the daemon runs it, arming by itself and stopping after
``experiment.duration_s``), judged by :mod:`furuta_rt.engine.experiment`.
The tests and ``tools/bench_rt.py`` run experiments through here too, so they
measure the path users run.
"""

from __future__ import annotations

import time
from typing import Callable, Optional

from furuta_rt.config.types import Config
from furuta_rt.engine import experiment
from furuta_rt.runtime import daemon
from furuta_rt.runtime.realtime import StatusLine, loop_summary


def realtime(
    cfg: Config,
    *,
    status_line: Optional[StatusLine] = None,
    warn: Callable[[str], None] = lambda m: None,
) -> experiment.RunResult:
    """Run the experiment in real time; ``sim_wall_s`` is the whole run's wall
    time.  Raises PermissionError or DaemonError (what to grant or fix) when
    the loop cannot start."""
    t0 = time.monotonic()
    sup = daemon.serve(cfg, mode="run", status_line=status_line, keep_records=True, warn=warn)
    recs = sup.records()
    assert sup.loop is not None and sup.ring is not None
    return experiment.judge(
        cfg,
        recs,
        sup.trip_cause,
        time.monotonic() - t0,
        loop=loop_summary(sup.loop, sup.ring, recs),
        log_path=None if sup.log_path is None else str(sup.log_path),
        backend=sup.loop.backend.report(),
    )
