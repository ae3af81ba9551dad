"""Running a sweep's points: in batches, through one C call per batch
(csrc/batch.c), in this process, a local process pool, or on a Dask
cluster (``dask.distributed``, the optional extra ``[cluster]``).

A batch is a list of (index, config); its result a list of rows.  A point
that fails (its parameters rejected by the core, or its batch lost with a
worker) comes back as a row with its error; a Ctrl-C (SIGINT) or a SIGTERM
stops the sweep and keeps every row that finished.

Why the signals set a flag instead of raising KeyboardInterrupt: the
interrupt is raised wherever the main thread happens to be, and in
``concurrent.futures.wait`` that can be between acquiring the futures'
locks; a lock left held blocks the pool's manager thread on its next
result, and ``shutdown(wait=True)`` then waits for ever (it hung a Ctrl-C
test on a loaded machine).  So the engines wait with a short timeout and
look at the flag; nothing is ever raised inside the library's locking.
"""

from __future__ import annotations

import ctypes
import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, nullcontext
from importlib.metadata import version
from typing import (
    Any,
    Callable,
    Dict,
    Iterable,
    Iterator,
    List,
    Optional,
    Sequence,
    TextIO,
    Tuple,
    Union,
)

from furuta_rt import params
from furuta_rt.config.types import Config
from furuta_rt.core import CoreError, batch_run, ffi, trip_name
from furuta_rt.engine import experiment
from furuta_rt.study import scheduler_addr, swingup_batch
from furuta_rt.study.sweep import apply

Row = Dict[str, Any]
#: (index, its config), or with a base (index, the dotted-key values it sets)
Item = Tuple[int, Union[Config, Dict[str, Any]]]

MAX_BATCH = 64
CONNECT_TIMEOUT_S = 10.0
POLL_S = 0.1  # how often a waiting engine looks at the stop flag


class ExecError(RuntimeError):
    """The execution engine could not be used (a message that says what to do)."""


# ---- one batch (runs in a worker) ------------------------------------------------


def result_row(r: Any) -> Row:
    """The table row of one ``fr_batch_result``: the names of `run --summary-json`
    (``state`` its end state, as :func:`furuta_rt.engine.experiment.judge` gives it)."""
    return {
        "mav_e": r.mav_e,
        "rms_e": r.rms_e,
        "rms_tau": r.rms_tau,
        "iae": r.iae,
        "ise": r.ise,
        "iae_fit.m": r.iae_fit_m,
        "iae_fit.b": r.iae_fit_b,
        "ise_fit.m": r.ise_fit_m,
        "ise_fit.b": r.ise_fit_b,
        "peak_tau_nm": r.peak_tau_nm,
        "peak_tau_window_nm": r.peak_tau_window_nm,
        "state": experiment.batch_end_state(r),
        "trip_cause": trip_name(r.trip_cause),
        "trip_t_s": r.trip_t_s,
        "ticks": int(r.ticks),
        **swingup_batch.row(r),
        "error": "",
    }


def run_batch(
    items: Sequence[Item], lanes: int = 4, base: Optional[Config] = None
) -> List[Tuple[int, Row]]:
    """Every point of a batch in one call into C; (index, row) per point.
    An item is (index, config), or with ``base`` (index, the dotted-key
    values that point sets over base)."""
    out: List[Tuple[int, Row]] = []
    good: List[int] = []
    exps = ffi.new("fr_batch_exp[]", max(len(items), 1))
    for idx, item in items:
        try:
            if isinstance(item, Config):
                cfg = item
            else:
                assert base is not None, "an item of dotted-key values needs the base"
                cfg = apply(base, item)
            params.batch_exp(exps[len(good)], cfg)
        except (KeyError, TypeError, ValueError, OverflowError) as e:
            out.append((idx, {"error": f"cannot build the experiment: {e}"}))
            continue
        good.append(idx)
    try:
        res, _ = batch_run(exps, len(good), lanes)
    except CoreError as e:
        return out + [(i, {"error": str(e)}) for i in good]
    for j, idx in enumerate(good):
        r = res[j]
        if r.status != 0:
            out.append(
                (
                    idx,
                    {
                        "error": "the core rejected this point's parameters "
                        f"(code {r.status}): run `furuta-rt check` on its config"
                    },
                )
            )
        else:
            out.append((idx, result_row(r)))
    return out


def _worker_signals() -> None:
    """A pool worker ignores Ctrl-C and SIGTERM (sent to the whole process
    group by a terminal or a batch system): the parent stops the pool, and
    the batch under way finishes and is kept.  A worker whose parent dies
    (SIGKILL, the OOM killer) is killed with it on Linux (PR_SET_PDEATHSIG):
    forked siblings hold the pool's pipes open, so it would otherwise wait
    on the queue for ever, and ignore a SIGTERM sent to clean it up."""
    parent = os.getppid()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - not glibc/musl
            pass
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)


# ---- stopping ---------------------------------------------------------------------


class Stop:
    """A request to stop, set by a signal (or by :meth:`request`): nothing
    new starts, the batches under way finish.  ``signum`` is the signal that
    asked (0: none), for the exit status 128 + signum.

    Plain attributes, no lock: a Python signal handler runs in the main
    thread between any two bytecodes, also inside another handler (Ctrl-C
    held down), and one that took a lock the interrupted code held (a
    threading.Event's, say) would wait for ever."""

    def __init__(self) -> None:
        self.signum = 0

    def request(self, signum: int = signal.SIGINT) -> None:
        if not self.signum:  # the first one is the one that asked
            self.signum = int(signum)

    def is_set(self) -> bool:
        return self.signum != 0


@contextmanager
def stop_on_signals(
    signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM), restore: bool = True
) -> Iterator[Stop]:
    """A :class:`Stop` that SIGINT and SIGTERM set while the block runs; the
    handlers before are put back after, or with ``restore`` False the
    signals are ignored from then on (a command about to exit: a Ctrl-C
    still arriving changes nothing; a Python handler left in place would be
    reset to the default one as the interpreter finalises, and that signal
    would kill the process after all).
    Off the main thread, where Python cannot install handlers, the Stop is
    only set by :meth:`Stop.request`."""
    stop = Stop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    old = {s: signal.getsignal(s) for s in signals}
    for s in signals:
        signal.signal(s, lambda signum, _frame: stop.request(signum))
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h if restore else signal.SIG_IGN)


# ---- batching and progress -------------------------------------------------------


def batch_size(n_points: int, workers: int, lanes: int) -> int:
    """About 4 batches per worker, at most MAX_BATCH points (about 0.6 s of
    work at 10 ms a point), a multiple of lanes where that is possible."""
    size = math.ceil(n_points / max(1, 4 * workers))
    size = max(1, min(MAX_BATCH, size))
    if size > lanes:
        size = lanes * math.ceil(size / lanes)
    return min(size, max(1, n_points))


def batches(items: Sequence[Item], size: int) -> List[List[Item]]:
    return [list(items[i : i + size]) for i in range(0, len(items), size)]


class Progress:
    """Points done, rate and time left on one line of stderr (rewritten in
    place on a terminal, a line every 10 % otherwise)."""

    def __init__(self, total: int, stream: Optional[TextIO] = None, enabled: bool = True) -> None:
        self.total, self.done, self.errors = total, 0, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self.skipped = 0  # points settled before the work (not in the rate)
        self._last = 0.0
        self._last_decile = -1

    def line(self) -> str:
        dt = time.monotonic() - self.t0
        rate = (self.done - self.skipped) / dt if dt > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        width = 24
        fill = int(width * self.done / self.total) if self.total else width
        eta = "--:--" if math.isnan(left) else f"{int(left) // 60:d}:{int(left) % 60:02d}"
        err = f", {self.errors} errors" if self.errors else ""
        return (
            f"[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} points, "
            f"{rate:.1f}/s, {eta} left{err}"
        )

    def settled(self, n: int, errors: int = 0) -> None:
        """Points done before any work (rows of errors found up front)."""
        self.done += n
        self.errors += errors
        self.skipped += n

    def update(self, n: int, errors: int = 0) -> None:
        self.done += n
        self.errors += errors
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            if now - self._last >= 0.25 or self.done >= self.total:
                self.stream.write("\r" + self.line())
                self.stream.flush()
                self._last = now
        else:
            decile = 10 * self.done // self.total
            if decile != self._last_decile:
                self._last_decile = decile
                self.stream.write(self.line() + "\n")
                self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\r" + self.line() + "\n")
            self.stream.flush()


# ---- engines ----------------------------------------------------------------------


def lost_rows(batch: Sequence[Item], why: str) -> List[Tuple[int, Row]]:
    return [(idx, {"error": why}) for idx, _ in batch]


def execute(
    items: Sequence[Item],
    *,
    workers: int = 1,
    scheduler: Optional[str] = None,
    size: Optional[int] = None,
    lanes: int = 4,
    on_rows: Optional[Callable[[List[Tuple[int, Row]]], None]] = None,
    client: Any = None,
    base: Optional[Config] = None,
    stop: Optional[Stop] = None,
) -> Tuple[Dict[int, Row], bool]:
    """Run the items (see :func:`run_batch`); returns ({index: row},
    interrupted).  ``scheduler``: a Dask scheduler address (tcp://HOST:PORT);
    otherwise ``workers`` processes (1: this process).  ``stop``: the caller's
    stop request (see :func:`stop_on_signals`); without one, SIGINT and
    SIGTERM stop the work while this runs."""
    with stop_on_signals() if stop is None else nullcontext(stop) as stop:
        rows: Dict[int, Row] = {}
        n_workers = workers
        if client is None and scheduler:
            client = connect(scheduler)
        if client is not None:
            n_workers = check_workers(client)
        bs = batches(items, size or batch_size(len(items), n_workers, lanes))

        def take(got: List[Tuple[int, Row]]) -> None:
            rows.update(got)
            if on_rows:
                on_rows(got)

        if client is not None:
            _run_dask(client, bs, lanes, base, take, stop)
        elif workers <= 1:
            for b in bs:
                if stop.is_set():
                    break
                take(run_batch(b, lanes, base))
        else:
            _run_pool(workers, bs, lanes, base, take, stop)
        return rows, stop.is_set()


def _pool_context() -> Any:
    return mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None


def _run_pool(
    workers: int,
    bs: List[List[Item]],
    lanes: int,
    base: Optional[Config],
    take: Callable[[List[Tuple[int, Row]]], None],
    stop: Stop,
) -> None:
    """The batches on one pool of worker processes.  A worker that dies
    breaks the pool for every batch not yet finished: those are run again,
    each in a process of its own (so a batch that kills its process again
    loses only its own rows)."""
    ex = ProcessPoolExecutor(
        max_workers=workers, mp_context=_pool_context(), initializer=_worker_signals
    )
    futs = {ex.submit(run_batch, b, lanes, base): b for b in bs}
    taken = set()
    broken: List[List[Item]] = []

    def collect(f: Any) -> None:
        taken.add(f)
        try:
            take(f.result())
        except BrokenProcessPool:
            broken.append(futs[f])
        except Exception as e:
            take(lost_rows(futs[f], f"batch failed: {e.__class__.__name__}: {e}"))

    pending = set(futs)
    while pending and not stop.is_set():
        done, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
        for f in done:
            collect(f)
    if stop.is_set():
        # nothing new starts; the batches under way finish (under a second
        # each) and are kept
        for f in futs:
            f.cancel()
        ex.shutdown(wait=True, cancel_futures=True)
        for f in futs:
            if f not in taken and f.done() and not f.cancelled():
                collect(f)
        return
    ex.shutdown(wait=True)
    if broken:
        _run_isolated(workers, broken, lanes, base, take, stop)


def _run_isolated(
    workers: int,
    bs: List[List[Item]],
    lanes: int,
    base: Optional[Config],
    take: Callable[[List[Tuple[int, Row]]], None],
    stop: Stop,
) -> None:
    """Each batch in a fresh process of its own, up to ``workers`` at once."""
    todo = list(bs)
    running: Dict[Any, Tuple[Any, List[Item]]] = {}
    while (todo or running) and not stop.is_set():
        while todo and len(running) < workers:
            b = todo.pop(0)
            ex = ProcessPoolExecutor(
                max_workers=1, mp_context=_pool_context(), initializer=_worker_signals
            )
            running[ex.submit(run_batch, b, lanes, base)] = (ex, b)
        done, _ = wait(list(running), timeout=POLL_S, return_when=FIRST_COMPLETED)
        for f in done:
            ex, b = running.pop(f)
            try:
                take(f.result())
            except BrokenProcessPool:
                take(
                    lost_rows(
                        b,
                        "lost: the worker process died running this batch, "
                        "twice (the other batches ran)",
                    )
                )
            except Exception as e:
                take(lost_rows(b, f"batch failed: {e.__class__.__name__}: {e}"))
            ex.shutdown(wait=True)
    # stopped: the batches under way finish and are kept
    for ex, _ in running.values():
        ex.shutdown(wait=True, cancel_futures=True)
    for f in running:
        if f.done() and not f.cancelled() and f.exception() is None:
            take(f.result())


def connect(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> Any:
    """A Dask client of the scheduler at address, or an ExecError saying why not."""
    try:
        from distributed import Client
    except ImportError:
        raise ExecError(
            "--scheduler needs Dask: pip install 'furuta-rt[cluster]' (dask[distributed])"
        ) from None
    try:
        scheduler_addr.probe(address, timeout_s)  # bounded; the client's timeout is not
        return Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except scheduler_addr.AddressError as e:
        raise ExecError(str(e)) from None
    except (OSError, TimeoutError) as e:
        raise ExecError(
            f"no Dask scheduler answered at {address} within {timeout_s:g} s "
            f"({e.__class__.__name__}: {e}): start one (`dask scheduler` and "
            "`dask worker ADDRESS` on each machine) or fix --scheduler"
        ) from None
    except ValueError as e:
        raise ExecError(f"--scheduler {address}: {e}; give tcp://HOST:PORT") from None


def _worker_version() -> str:
    """furuta-rt's version and the C batch entry's, where this runs (the C
    core loads there too)."""
    return f"{version('furuta-rt')} (fr_batch_exp {ffi.sizeof('fr_batch_exp')} bytes)"


def check_workers(
    client: Any, timeout_s: float = CONNECT_TIMEOUT_S, expected: Optional[str] = None
) -> int:
    """The cluster's worker threads, once every worker has shown it can run
    a batch (furuta-rt of this version imports there); an ExecError
    otherwise, before any work."""
    deadline = time.monotonic() + timeout_s
    while not client.nthreads():
        if time.monotonic() > deadline:
            raise ExecError(
                f"the Dask scheduler has no workers after {timeout_s:g} s: start "
                "some (`dask worker ADDRESS --nthreads 1`)"
            )
        time.sleep(0.1)
    mine = expected or _worker_version()
    try:
        seen = client.run(_worker_version)
    except Exception as e:
        raise ExecError(
            f"the Dask workers cannot run furuta-rt ({e.__class__.__name__}: {e}): "
            f"install furuta-rt[cluster] {mine.split()[0]} on every worker"
        ) from None
    wrong = {w: v for w, v in seen.items() if v != mine}
    if wrong:
        w, v = next(iter(wrong.items()))
        raise ExecError(
            f"Dask worker {w} runs furuta-rt {v}, this is {mine}: install the same "
            "version on every worker"
        )
    return max(1, sum(client.nthreads().values()))


def _run_dask(
    client: Any,
    bs: List[List[Item]],
    lanes: int,
    base: Optional[Config],
    take: Callable[[List[Tuple[int, Row]]], None],
    stop: Stop,
) -> None:
    from distributed import as_completed

    futs = client.map(run_batch, bs, lanes=lanes, base=base, pure=False)
    batch_of = {f.key: b for f, b in zip(futs, bs)}
    taken = set()
    ac = as_completed(futs, loop=client.loop)
    while not ac.is_empty() and not stop.is_set():
        got = ac.next_batch(block=False)
        if not got:
            time.sleep(POLL_S / 10)  # a result is taken within 10 ms of its end
            continue
        for f in got:
            taken.add(f.key)
            try:
                take(f.result())
            except Exception as e:
                take(
                    lost_rows(
                        batch_of[f.key], f"batch failed on the cluster: {e.__class__.__name__}: {e}"
                    )
                )
    if stop.is_set():
        client.cancel([f for f in futs if f.status != "finished"])
        for f in futs:
            if f.key not in taken and f.status == "finished":
                take(f.result())


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1


def run_configs(
    cfgs: Iterable[Config], workers: int = 1, lanes: int = 4, client: Any = None
) -> List[Row]:
    """Rows for a list of configs, in order (for tune)."""
    items = list(enumerate(cfgs))
    rows, interrupted = execute(items, workers=workers, lanes=lanes, client=client)
    if interrupted:
        raise KeyboardInterrupt
    return [rows[i] for i, _ in items]
