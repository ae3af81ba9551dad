"""The drain thread: writes the run log off the supervisor's cycle.

The supervisor drains the ring every cycle (a memory copy) and hands the
records and its events to this thread, which does the file I/O.  A slow or
stuck disk (an SD card, a network mount) then delays the log, never the
heartbeat or the control socket.  The hand-off is bounded: when
``max_pending`` blocks wait, a new block is dropped and counted (as the RT
ring does), and the count is in `status` and in the log's last event.
"""
from __future__ import annotations

import datetime as _dt
import queue
import threading
import time
from pathlib import Path
from typing import Any, Optional, Tuple

import numpy as np

from .logs import LogWriter

_STOP = object()


class LogThread:
    def __init__(self, writer: LogWriter, max_pending: int = 4096) -> None:
        self.writer = writer
        self.path: Path = writer.path
        self.dropped_blocks = 0
        self.dropped_records = 0
        self.error: Optional[str] = None  # the first write error, for status
        self._q: "queue.Queue[Any]" = queue.Queue(max_pending)
        self._t = threading.Thread(target=self._run, name="furuta-rt-log", daemon=True)
        self._t.start()

    # ---- the supervisor's side (never blocks) ----------------------------------

    def records(self, recs: np.ndarray) -> None:
        if len(recs):
            self._put(("records", recs), len(recs))

    def event(self, kind: str, **data: Any) -> None:
        when = _dt.datetime.now(_dt.timezone.utc).isoformat()  # when it happened
        self._put(("event", kind, when, data), 0)

    def _put(self, item: Tuple[Any, ...], n_records: int) -> None:
        try:
            self._q.put_nowait(item)
        except queue.Full:
            self.dropped_blocks += 1
            self.dropped_records += n_records

    @property
    def records_written(self) -> int:
        return self.writer.records_written

    @property
    def pending(self) -> int:
        return self._q.qsize()

    def close(self, timeout_s: float = 30.0) -> bool:
        """Write what is queued, the drop count, fsync and close; False if the
        disk did not take it within timeout_s (the thread is left to finish)."""
        end = time.monotonic() + timeout_s
        try:
            if self.dropped_blocks:
                when = _dt.datetime.now(_dt.timezone.utc).isoformat()
                self._q.put(("event", "log_dropped", when, {"blocks": self.dropped_blocks,
                             "records": self.dropped_records}), timeout=timeout_s)
            self._q.put(_STOP, timeout=max(0.0, end - time.monotonic()))
        except queue.Full:
            return False
        self._t.join(max(0.0, end - time.monotonic()))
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
                else:
                    _, kind, when, data = item
                    self.writer.event(kind, wall_time=when, **data)
            except Exception as e:  # keep going: control does not depend on the log
                if self.error is None:
                    self.error = f"{type(e).__name__}: {e}"
        try:
            self.writer.close()
        except Exception as e:
            if self.error is None:
                self.error = f"{type(e).__name__}: {e}"
