"""Terminating signals: every one a run can receive ends it the way Ctrl-C does.

``kill`` and ``timeout`` send SIGTERM, a batch scheduler SIGTERM (then SIGKILL after a grace period), a
dropped SSH connection SIGHUP, Ctrl-C SIGINT and Ctrl-\\ SIGQUIT. :data:`TERMINATING` lists those this
platform has. Two ways to receive them:

- :func:`stop_on_signals` (while a run steps): the signal only sets a :class:`StopRequest` (with its name
  and number), and the master ends the run at its next communication step, status ``interrupted``, every
  recorded row kept, every FMU terminated and freed. Nothing is raised where the signal lands (often
  inside an FMU's Python, where pythonfmu would turn an exception into fmi2Fatal). The first signal puts
  the previous handlers back, so a second one acts at once.
- :func:`raise_on_signals` (around a whole command, outside the runs): SIGTERM, SIGHUP and SIGQUIT raise
  :class:`Terminated`, a KeyboardInterrupt, as SIGINT raises KeyboardInterrupt by default: ``finally``
  blocks run, output files under temporary names are removed, exit hooks run (FMU folders removed, idle
  instances freed).

Either way a process exits with 128 + the signal's number (130 for SIGINT, 143 SIGTERM, 129 SIGHUP, 131
SIGQUIT), as a shell reports a process the signal killed: :func:`exit_code`. SIGKILL cannot be caught; the
row journal (harness/engine/files.py) keeps what was recorded before it.

Handlers can only be set in the main thread: elsewhere both context managers do nothing.
"""
from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterable, Iterator

__all__ = ["TERMINATING", "StopRequest", "Terminated", "stop_on_signals", "stop_on_sigint", "raise_on_signals",
           "signal_name", "exit_code"]

TERMINATING: tuple[int, ...] = tuple(int(getattr(signal, n)) for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                                     if hasattr(signal, n))
"""The terminating signals a run handles (those this platform has)."""


def signal_name(signum: int | None) -> str:
    try:
        return signal.Signals(signum).name
    except (TypeError, ValueError):
        return f"signal {signum}"


def exit_code(signum: int | None) -> int:
    """The exit status of a process ended by ``signum`` (128 + n; SIGINT when unknown)."""
    return 128 + int(signum if signum else signal.SIGINT)


class StopRequest:
    """Ask a run to stop before its next communication step, from a signal handler or another thread.

    Only attributes are set (atomic under the GIL): nothing is raised where the run happens to be, and the
    master reads ``reason`` once per step at the cost of one attribute lookup. ``signum``: the signal that
    asked, if one did."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self.signum: int | None = None

    def set(self, reason: str = "stop requested", signum: int | None = None) -> None:
        if self.reason is None:  # the first reason is the one reported
            self.signum = signum
            self.reason = reason

    def is_set(self) -> bool:
        return self.reason is not None


class Terminated(KeyboardInterrupt):
    """SIGTERM, SIGHUP or SIGQUIT outside a run (:func:`raise_on_signals`): a KeyboardInterrupt, so code that
    cleans up after Ctrl-C does the same for it. ``signum``: the signal."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(signal_name(signum))

    def __reduce__(self):
        return type(self), (self.signum,)


def _install(signals: Iterable[int], handler) -> dict[int, object] | None:
    """Set ``handler`` for each signal still handled by Python or the default action; returns the previous
    handlers (None outside the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = {}
    for s in signals:
        old = signal.getsignal(s)
        if old is None or old is signal.SIG_IGN:  # ignored on purpose (nohup), or set outside Python
            continue
        previous[s] = old
        signal.signal(s, handler)
    return previous


def _restore(previous: dict[int, object]) -> None:
    for s, old in previous.items():
        signal.signal(s, old)


@contextlib.contextmanager
def stop_on_signals(stop: StopRequest, signals: Iterable[int] = TERMINATING) -> Iterator[StopRequest]:
    """While inside, each of ``signals`` only sets ``stop`` (reason: the signal's name); the run then ends at
    its next communication step with status "interrupted" and its rows kept. The first one restores the
    previous handlers, so a second signal acts at once (a run that does not reach its next step is not
    waited for). The previous handlers are restored on leaving. Signals that are ignored (``nohup``) stay
    ignored."""
    previous: dict[int, object] = {}

    def handler(signum, frame):
        stop.set(signal_name(signum), signum)
        _restore(previous)

    installed = _install(signals, handler)
    if installed is None:
        yield stop
        return
    previous.update(installed)
    try:
        yield stop
    finally:
        _restore(previous)


def stop_on_sigint(stop: StopRequest):
    """:func:`stop_on_signals` for SIGINT alone (Ctrl-C)."""
    return stop_on_signals(stop, (signal.SIGINT,))


def _raise(signum, frame):
    raise Terminated(signum)


@contextlib.contextmanager
def raise_on_signals(signals: Iterable[int] | None = None) -> Iterator[None]:
    """While inside, SIGTERM, SIGHUP and SIGQUIT (default: every one of :data:`TERMINATING` but SIGINT, which
    already raises KeyboardInterrupt) raise :class:`Terminated` in the main thread."""
    if signals is None:
        signals = [s for s in TERMINATING if s != signal.SIGINT]
    previous = _install(signals, _raise)
    try:
        yield
    finally:
        if previous:
            _restore(previous)
