"""The episode bound (``--episode-timeout S``): an episode, or a policy module's import,
that does not return within S seconds.

* :func:`time_limit`: inside, SIGALRM raises :class:`EpisodeTimeout` after ``seconds``
  and then every :data:`REPEAT_S` until the block is left (so that a policy that swallows
  the first one meets the next). :class:`EpisodeTimeout` derives from
  :class:`BaseException`: a policy's ``except Exception`` does not catch it.
* :func:`call_bounded`: ``fn(job)`` under the bound; a timeout is returned as the job's
  error outcome (``EpisodeTimeout: ...``), never raised. Every backend runs its episodes
  through it: in this process, in a pool worker, in a Ray task.
* :func:`import_module`: :func:`importlib.import_module` under the bound set by
  :func:`set_import_timeout` (the study commands set it to ``--episode-timeout``); a
  timeout is a ValueError naming the module, so that a spec whose module never finishes
  importing is a usage error before any episode.

A process-pool worker that ignores SIGALRM (a policy blocked in C code with the signal
masked) is killed by the pool once the bound plus :data:`KILL_GRACE_S` has passed
(:mod:`crowrow_env.study.pool`).

SIGALRM exists on POSIX only and is handled in the main thread only: elsewhere (Windows,
a thread) the bound is not applied. Where a bound is already running (an import inside
a bounded episode), the outer bound covers the inner one.
"""

from __future__ import annotations

import importlib
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import Any

#: Seconds between the repeated alarms after the first.
REPEAT_S = 1.0
#: Seconds past the bound after which a pool kills a worker that did not stop.
KILL_GRACE_S = 5.0

_import_timeout: list[float | None] = [None]


class EpisodeTimeout(BaseException):
    """An episode (or an import) ran past ``--episode-timeout``."""


def check_timeout(seconds: float | None) -> float | None:
    """``seconds`` as a float > 0 (None: no bound); ValueError otherwise."""
    if seconds is None:
        return None
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not (
            0 < float(seconds) < float("inf")):
        raise ValueError(f"episode_timeout must be a finite number of seconds > 0 or None, "
                         f"got {seconds!r}")
    return float(seconds)


def _can_alarm() -> bool:
    return hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()


@contextmanager
def time_limit(seconds: float | None, what: str) -> Iterator[None]:
    """Inside: :class:`EpisodeTimeout` ("``what`` did not return within S s") after
    ``seconds`` (None: no bound)."""
    if seconds is None or not _can_alarm() or signal.getitimer(signal.ITIMER_REAL)[0] > 0:
        yield
        return

    def on_alarm(signum: int, frame: object) -> None:
        raise EpisodeTimeout(f"{what} did not return within {seconds:g} s "
                             f"(--episode-timeout)")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, float(seconds), REPEAT_S)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def call_bounded(fn: Callable[[Any], Any], job: Any, timeout: float | None) -> Any:
    """``fn(job)`` (an episode: :func:`~crowrow_env.study.runner.run_job`) within
    ``timeout`` seconds; past it, the job's error outcome ``EpisodeTimeout: ...``."""
    from crowrow_env.study.runner import EpisodeOutcome

    if timeout is None:
        return fn(job)
    what = (f"episode {job.spec} seed {job.seed}" if hasattr(job, "spec")
            else f"{getattr(fn, '__name__', 'the call')}({job!r})")
    try:
        with time_limit(timeout, what):
            return fn(job)
    except EpisodeTimeout as exc:
        return EpisodeOutcome(job, None, f"EpisodeTimeout: {exc}", float(timeout))


def set_import_timeout(seconds: float | None) -> None:
    """The bound of :func:`import_module` (None: none)."""
    _import_timeout[0] = check_timeout(seconds)


def import_module(name: str) -> ModuleType:
    """:func:`importlib.import_module` within the bound of :func:`set_import_timeout`; a
    module that does not finish importing in time is a ValueError. Inside an episode's
    bound (an alarm already running) the import is the episode's: its timeout stays an
    :class:`EpisodeTimeout`."""
    seconds = _import_timeout[0]
    if seconds is None or not _can_alarm() or signal.getitimer(signal.ITIMER_REAL)[0] > 0:
        return importlib.import_module(name)
    try:
        with time_limit(seconds, f"the import of {name!r}"):
            return importlib.import_module(name)
    except EpisodeTimeout as exc:
        raise ValueError(str(exc)) from None
