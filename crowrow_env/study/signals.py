"""Stop signals: SIGINT (Ctrl-C) and SIGTERM stop a study the same way.

SIGTERM is what ``timeout``, systemd, Slurm and Kubernetes send before they kill a job.
Inside a study command both signals are handled as Ctrl-C always was: the workers are
stopped, the finished episodes are written as a table marked ``incomplete``, and the
command exits with 128 + the signal's number (130 for SIGINT, 143 for SIGTERM).

* :func:`stop_signals_raise`: the signals raise :class:`StopRequested` (a
  :class:`KeyboardInterrupt`) wherever the main thread is, as SIGINT does by default;
  used around a whole command and around episodes run in this process;
* :func:`stop_signals_as_flag`: the signals only set a flag, which a backend's loop
  checks at least every poll, so that a signal is never lost inside a pool's own
  bookkeeping (:mod:`crowrow_env.study.pool`, :mod:`crowrow_env.study.ray_backend`);
* :func:`last_stop_signal`: the last stop signal received, for the exit status.

Signal handlers can be set in the main thread only; elsewhere both context managers
change nothing.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

#: The signals that stop a study: SIGINT (Ctrl-C) and SIGTERM.
STOP_SIGNALS: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)

_received: list[int] = []  # the stop signals received since the last reset


class StopRequested(KeyboardInterrupt):
    """A stop signal (``signum``) received in this process: a KeyboardInterrupt, so that
    every caller that handles Ctrl-C handles SIGTERM the same way. An episode that
    raises a plain KeyboardInterrupt of its own is a failed episode, not a stop."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = int(signum)


def last_stop_signal() -> int | None:
    """The last stop signal received since :func:`reset`, or None."""
    return _received[-1] if _received else None


def reset() -> None:
    """Forget the stop signals received so far (a new command starts)."""
    _received.clear()


def exit_status() -> int:
    """128 + the last stop signal's number (130 where none was recorded: a plain
    Ctrl-C, as a shell reports it)."""
    return 128 + (last_stop_signal() or signal.SIGINT)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def stop_signals_raise() -> Iterator[None]:
    """Inside: SIGINT and SIGTERM raise :class:`StopRequested` in the main thread."""
    if not _main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        _received.append(signum)
        raise StopRequested(signum)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class StopFlag:
    """Set by a stop signal: :meth:`is_set`, and :attr:`signum` the signal received."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.signum: int = signal.SIGINT

    def set(self, signum: int) -> None:
        self.signum = int(signum)
        _received.append(int(signum))
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def raise_if_set(self) -> None:
        """:class:`StopRequested` of the signal received, if one was."""
        if self.is_set():
            raise StopRequested(self.signum)


@contextmanager
def stop_signals_as_flag() -> Iterator[StopFlag]:
    """Inside: SIGINT and SIGTERM set the :class:`StopFlag` yielded instead of raising
    wherever the main thread happens to be; the caller checks it (at least every poll)
    and raises there. Outside the main thread the flag is never set."""
    flag = StopFlag()
    if not _main_thread():
        yield flag
        return
    previous = {s: signal.signal(s, lambda signum, frame: flag.set(signum))
                for s in STOP_SIGNALS}
    try:
        yield flag
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
