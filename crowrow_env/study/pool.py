"""The local process pool of :class:`~crowrow_env.study.runner.LocalBackend`: episodes on
spawned worker processes that never outlive the run, never lose the others' episodes
and never hang it.

:func:`imap_pool` runs ``fn`` over the items on a :class:`ProcessPoolExecutor` of
spawned workers (spawn, not fork: PyBullet and threaded BLAS do not survive a fork),
with at most one episode per worker in flight, and yields ``(index, outcome)`` as each
finishes.

* **A stop signal** (SIGINT, SIGTERM) to the parent: the workers are terminated at once
  and :class:`~crowrow_env.study.signals.StopRequested` is raised
  (:func:`~crowrow_env.study.signals.stop_signals_as_flag`). The workers ignore SIGINT (a
  terminal's Ctrl-C reaches the whole process group; the parent alone decides).
* **The parent dies** (even by SIGKILL): each worker asks the kernel for SIGKILL when its
  parent exits (``prctl(PR_SET_PDEATHSIG)``, Linux), and a watchdog thread in each
  worker exits it within :data:`WATCHDOG_S` once its parent is gone (any POSIX system).
  The multiprocessing resource tracker exits once the parent and the workers are gone.
* **A worker dies** (the OOM killer, a crash, ``os._exit``): its episode is returned as
  an error outcome (``WorkerDied: ...``, with the exit code or signal), the pool is
  rebuilt, and the episodes the other workers were running are run again (the same
  results: an episode is a pure function of its job).
* **An episode runs past the bound** (``timeout``): SIGALRM stops it inside the worker
  (:func:`~crowrow_env.study.timeouts.call_bounded`); a worker that does not stop
  (SIGALRM masked, stuck in C code) is killed once the bound plus
  :data:`~crowrow_env.study.timeouts.KILL_GRACE_S` has passed, and its episode is
  returned as ``EpisodeTimeout: ...``.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from crowrow_env.study.signals import stop_signals_as_flag
from crowrow_env.study.timeouts import KILL_GRACE_S, call_bounded

#: How often (s) the pool's loop looks for a stop signal, a dead worker or a timeout.
POLL_S = 0.2
#: How often (s) a worker's watchdog looks whether its parent is still alive.
WATCHDOG_S = 1.0
#: ``prctl`` option: the signal a process receives when its parent exits (Linux).
PR_SET_PDEATHSIG = 1

_started: Any = None  # in a worker: the shared array of the pid that started each item


def _die_with_parent(parent_pid: int) -> None:
    """Make this process exit when ``parent_pid`` does: PR_SET_PDEATHSIG where the
    kernel has it, and a watchdog thread everywhere."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL),
                                                    0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(1)

    def watch() -> None:
        with contextlib.suppress(AttributeError, ValueError):  # signals go to the main thread
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM, signal.SIGINT,
                                                      signal.SIGTERM})
        while True:
            time.sleep(WATCHDOG_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="crowrow-parent-watchdog", daemon=True).start()


def _init_worker(parent_pid: int, started: Any) -> None:
    """Worker initializer: one thread per worker, SIGINT ignored, exit with the parent,
    and the shared ``started`` array where each episode writes its worker's pid."""
    from crowrow_env.study.runner import one_thread_per_worker

    global _started
    _started = started
    one_thread_per_worker()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent_pid)


def _run_item(fn: Callable[[Any], Any], timeout: float | None, index: int, item: Any) -> Any:
    """In a worker: record this process as the one running item ``index``, then run it
    within the bound."""
    if _started is not None:
        _started[index] = os.getpid()
    return call_bounded(fn, item, timeout)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Drop the episodes that have not started and terminate the running workers now (a
    pool's own shutdown would wait for their episodes to end). The pool cancels its
    queued futures itself (``cancel_futures``): a future cancelled from outside would
    make its manager thread fail on marking it broken (CPython 3.11)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())  # shutdown clears it
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(timeout=5.0)


def _death(exitcode: int | None) -> str:
    if exitcode is None:
        return "the pool broke before this episode's worker was known"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


def imap_pool(fn: Callable[[Any], Any], items: Sequence[Any], workers: int,
              timeout: float | None,
              error: Callable[[Any, str], Any]) -> Iterator[tuple[int, Any]]:
    """Run ``fn`` over ``items`` on ``workers`` spawned processes (module docstring);
    ``error(item, text)`` builds the error outcome of an item whose worker died. An
    exception ``fn`` raises (:func:`~crowrow_env.study.runner.run_job` raises none) is
    raised to the consumer."""
    ctx = mp.get_context("spawn")
    todo = deque(range(len(items)))
    n = max(1, min(workers, len(items)))
    with stop_signals_as_flag() as stop:
        while todo:
            started = ctx.Array("q", len(items), lock=False)
            pool = ProcessPoolExecutor(n, mp_context=ctx, initializer=_init_worker,
                                       initargs=(os.getpid(), started))
            running: dict[Future[Any], int] = {}
            procs: dict[int, Any] = {}
            since: dict[int, float] = {}  # item -> when its start was first seen
            overdue: set[int] = set()  # items whose worker was killed past the bound
            try:
                while todo or running:
                    while todo and len(running) < n and not _broken(pool):
                        i = todo.popleft()
                        started[i] = 0
                        running[pool.submit(_run_item, fn, timeout, i, items[i])] = i
                    procs.update(getattr(pool, "_processes", None) or {})
                    done, _ = wait(running, timeout=POLL_S, return_when=FIRST_COMPLETED)
                    stop.raise_if_set()
                    procs.update(getattr(pool, "_processes", None) or {})
                    broken = _broken(pool) or any(
                        isinstance(f.exception(), BrokenProcessPool) for f in done)
                    if broken:
                        wait(running, timeout=10.0)  # every running future is marked
                        done = {f for f in running if f.done() and f.exception() is None}
                    for fut in done:  # fn's own exceptions are raised here, as fn's
                        yield running.pop(fut), fut.result()
                        stop.raise_if_set()
                    if broken:
                        for i, outcome in _after_break(pool, running, started, procs,
                                                       overdue, items, todo, error):
                            yield i, outcome
                            stop.raise_if_set()
                        break  # a new pool for the rest
                    if timeout is not None:
                        _kill_overdue(running, started, since, overdue, timeout)
            except BaseException:  # a stop signal, or a consumer that stops early
                _stop_pool(pool)
                raise
            pool.shutdown(wait=True)


def _broken(pool: ProcessPoolExecutor) -> bool:
    return bool(getattr(pool, "_broken", False))


def _kill_overdue(running: dict[Future[Any], int], started: Any, since: dict[int, float],
                  overdue: set[int], timeout: float) -> None:
    """SIGKILL the worker of each running item past ``timeout`` + the grace."""
    now = time.monotonic()
    for i in running.values():
        pid = started[i]
        if not pid:
            continue
        t0 = since.setdefault(i, now)
        if i not in overdue and now - t0 > timeout + KILL_GRACE_S:
            overdue.add(i)
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)


def _after_break(pool: ProcessPoolExecutor, running: dict[Future[Any], int], started: Any,
                 procs: dict[int, Any], overdue: set[int], items: Sequence[Any],
                 todo: deque[int], error: Callable[[Any, str], Any]
                 ) -> Iterator[tuple[int, Any]]:
    """A worker died, so the pool is broken: the items whose worker died are error
    outcomes; the others that were running go back to the front of ``todo``.

    The executor terminates the surviving workers with SIGTERM when it finds the pool
    broken, so a worker that died otherwise is the cause. Where none can be told apart
    (e.g. every worker got SIGTERM from outside), every item that was running is, so
    that each rebuild of the pool settles at least one item."""
    pool.shutdown(wait=False, cancel_futures=True)
    dead: dict[int, int | None] = {}
    for i in running.values():
        proc = procs.get(started[i])
        if proc is not None:
            proc.join(timeout=5.0)
            dead[i] = proc.exitcode
    culprits = ({i for i, code in dead.items() if code != -signal.SIGTERM} or set(dead)
                or set(running.values()))
    back = [i for i in running.values() if i not in culprits]
    running.clear()
    todo.extendleft(sorted(back, reverse=True))
    for i in sorted(culprits):
        if i in overdue:
            text = (f"EpisodeTimeout: episode {items[i].spec} seed {items[i].seed} did not "
                    f"return within the bound (--episode-timeout) and its worker did not "
                    f"stop; the worker was killed")
        else:
            text = (f"WorkerDied: the worker process running this episode died "
                    f"({_death(dead.get(i))}); the pool was restarted and the other "
                    f"episodes kept")
        yield i, error(items[i], text)
