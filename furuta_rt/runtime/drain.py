"""The drain thread: writes the run log off the supervisor's cycle.

The supervisor drains the ring every cycle (a memory copy) and hands the
records and its events to this thread, which does the file I/O.  A slow or
stuck disk (an SD card, a network mount) then delays the log, never the
heartbeat or the control socket.  The hand-off is bounded for records: when
``max_pending`` blocks wait, a new block of records is dropped and counted
(as the RT ring does), and the count is in `status` and in the log's last
event.  Events (a trip, a set, the stop) are small and rare and are never
dropped, nor are the records handed over with ``keep=True`` (the last ones,
with the zero-torque tick).  A block the disk refuses (full) is dropped and
counted the same way; the file stays readable past it.
"""

from __future__ import annotations

import datetime as _dt
import queue
import threading
from pathlib import Path
from typing import Any, Optional

import numpy as np

from furuta_rt.engine.logs import LogWriter

_STOP = object()


class LogThread:
    def __init__(self, writer: LogWriter, max_pending: int = 4096) -> None:
        self.writer = writer
        self.path: Path = writer.path
        self.dropped_blocks = 0
        self.dropped_records = 0
        self.error: Optional[str] = None  # the first write error, for status
        self.max_pending = max_pending
        self.failed_blocks = 0  # refused by the disk (counted in the thread)
        self._q: queue.Queue[Any] = queue.Queue()  # bounded by records() for records
        self._t = threading.Thread(target=self._run, name="furuta-rt-log", daemon=True)
        try:
            self._t.start()
        except Exception:
            writer.close()
            raise

    # ---- the supervisor's side (never blocks) ----------------------------------

    def records(self, recs: np.ndarray, keep: bool = False) -> None:
        if not len(recs):
            return
        if not keep and self._q.qsize() >= self.max_pending:
            self.dropped_blocks += 1
            self.dropped_records += len(recs)
            return
        self._q.put(("records", recs))

    def event(self, kind: str, **data: Any) -> None:
        when = _dt.datetime.now(_dt.timezone.utc).isoformat()  # when it happened
        self._q.put(("event", kind, when, data))

    @property
    def records_written(self) -> int:
        return self.writer.records_written

    @property
    def pending(self) -> int:
        return self._q.qsize()

    def close(self, timeout_s: float = 5.0) -> bool:
        """Write what is queued, the drop count, fsync and close; False if the
        disk did not take it within timeout_s (the thread is left to finish,
        and what it has not written is lost with the process).  The default
        stays under the unit's TimeoutStopSec=10s."""
        self._q.put(("drops", None))  # the thread adds its own refusals
        self._q.put(_STOP)
        self._t.join(timeout_s)
        return not self._t.is_alive()

    # ---- the thread ------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is _STOP:
                break
            try:
                if item[0] == "records":
                    self.writer.records(item[1])
                elif item[0] == "drops":
                    if self.dropped_blocks or self.failed_blocks:
                        self.writer.event(
                            "log_dropped",
                            blocks=self.dropped_blocks,
                            records=self.dropped_records,
                            refused_by_disk=self.failed_blocks,
                        )
                else:
                    _, kind, when, data = item
                    if kind == "stop" and (self.dropped_blocks or self.failed_blocks):
                        # the last word on the file: what it lacks (the
                        # log_dropped event after it may not fit on a full disk)
                        data = {
                            **data,
                            "log_incomplete": True,
                            "log_dropped_blocks": self.dropped_blocks,
                            "log_refused_blocks": self.failed_blocks,
                        }
                    self.writer.event(kind, wall_time=when, **data)
            except Exception as e:  # keep going: control does not depend on the log
                self.failed_blocks += 1
                if self.error is None:
                    self.error = f"{type(e).__name__}: {e}"
        try:
            self.writer.close()
        except Exception as e:
            if self.error is None:
                self.error = f"{type(e).__name__}: {e}"
