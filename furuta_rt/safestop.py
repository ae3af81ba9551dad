"""The safe stop on signals: one mechanism for the daemon and for every
command that writes torque (``hw calibrate``, ``identify``, any future
excitation).

:class:`StopSignals` catches every signal whose default action ends or
stops the process (:data:`STOP_SIGNALS`) and hands it to a callback; every
signal it catches is also noted process-wide (:func:`received_since`), so
a command whose real-time run went through the daemon's loop (which takes
the signal itself, for its own safe stop: zero torque, log flushed) learns
afterwards that it was asked to stop.

The daemon's callback sets a flag its supervision loop polls
(:class:`furuta_rt.runtime.daemon.Signals`).  A command uses
:func:`torque_guard`: the first signal writes zero torque at once (the
``zero`` the command registered) and raises :class:`StopSignal` in the
main thread, so the command ends there (its ``finally`` blocks write zero
again) and writes nothing; later signals while it unwinds are noted, not
raised again; a second SIGINT writes zero and exits at once (130), as the
daemon's does.  The command's exit status is 128 + the signal's number.
"""

from __future__ import annotations

import contextlib
import os
import signal
from typing import Any, Callable, Iterator, List, Optional


def _stop_signals() -> List[int]:
    """Every signal whose default action ends or stops the process and that
    can be caught (SIGKILL and SIGSTOP cannot: the charge pump covers them;
    the synchronous faults SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGABRT, SIGSYS
    and SIGTRAP cannot go on safely either).  SIGPIPE and SIGXFSZ stay
    ignored, as Python sets them: a broken pipe or a file over the limit is
    an error of that call, not a reason to die."""
    names = [
        "SIGTERM",
        "SIGINT",
        "SIGHUP",
        "SIGQUIT",
        "SIGUSR1",
        "SIGUSR2",
        "SIGALRM",
        "SIGVTALRM",
        "SIGPROF",
        "SIGXCPU",
        "SIGIO",
        "SIGPWR",
        "SIGSTKFLT",
        "SIGTSTP",
        "SIGTTIN",
        "SIGTTOU",
    ]
    out = [int(getattr(signal, n)) for n in names if hasattr(signal, n)]
    out += list(range(signal.SIGRTMIN, signal.SIGRTMAX + 1))
    return sorted(set(out))


#: the signals that take the safe stop (as SIGTERM does)
STOP_SIGNALS = _stop_signals()

#: every stop signal caught by any StopSignals in this process, in order
_received: List[int] = []


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def received_count() -> int:
    return len(_received)


def received_since(mark: int) -> Optional[int]:
    """The first stop signal caught since ``received_count()`` was ``mark``."""
    return _received[mark] if len(_received) > mark else None


class StopSignal(BaseException):
    """A stop signal ended a torque-writing command (zero torque written).
    A BaseException, as KeyboardInterrupt: no ``except Exception`` on the
    way out swallows it."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.name = signal_name(signum)
        super().__init__(f"stopped by {self.name}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


class StopSignals:
    """Handlers for every signal of STOP_SIGNALS calling ``on_signal(signum)``
    (after noting it process-wide); :meth:`restore` puts the old ones back."""

    def __init__(self, on_signal: Callable[[int], None]) -> None:
        self._on_signal = on_signal
        self._old = {s: signal.signal(s, self._on) for s in STOP_SIGNALS}

    def _on(self, signum: int, frame: Any) -> None:
        _received.append(signum)
        self._on_signal(signum)

    def restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


class Guard:
    """What :func:`torque_guard` yields: ``zero`` may be set (or replaced)
    once the command holds its output; :meth:`check` raises StopSignal if a
    stop signal came since the guard began (one the daemon's loop took)."""

    def __init__(self, zero: Optional[Callable[[], None]]) -> None:
        self.zero = zero
        self.signum: Optional[int] = None
        self.ints = 0
        self._mark = received_count()

    def _zero(self) -> None:
        if self.zero is not None:
            try:
                self.zero()
            except Exception:  # the command's finally blocks retry; it stops either way
                pass

    def on_signal(self, signum: int) -> None:
        if signum == signal.SIGINT:
            self.ints += 1
            if self.ints >= 2:
                self._zero()
                os._exit(130)
        if self.signum is not None:
            return  # already unwinding: noted, not raised again
        self.signum = signum
        self._zero()
        raise StopSignal(signum)

    def check(self) -> None:
        got = self.signum if self.signum is not None else received_since(self._mark)
        if got is not None:
            self.signum = got
            raise StopSignal(got)


@contextlib.contextmanager
def torque_guard(zero: Optional[Callable[[], None]] = None) -> Iterator[Guard]:
    """The safe stop of a command that writes torque: see the module's doc."""
    g = Guard(zero)
    handlers = StopSignals(g.on_signal)
    try:
        yield g
    finally:
        handlers.restore()
