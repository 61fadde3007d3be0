"""Episodes on Ray: :class:`RayBackend`, one Ray task per :class:`EpisodeJob`.

``run_jobs(jobs, backend=RayBackend())`` runs each episode as one Ray task, on this
machine (a local Ray started here, ``num_cpus`` CPUs) or on an existing cluster
(``address``, e.g. ``"127.0.0.1:6379"``). The outcomes stream back through
``ray.wait`` as episodes finish, under :func:`~crowrow_env.study.runner.run_jobs`'s
progress bar, and come back in job order: the same outcomes as the local backend, since
an episode is a pure function of its job.

**What travels.** A task carries the job (plain data: the policy spec string, the env
kwargs and the seed) and :func:`~crowrow_env.study.runner.run_job` by reference (its
module name): each worker imports ``crowrow_env`` and builds the policy from its spec.
No policy object is pickled from the driver. Every node must therefore import the same
``crowrow_env`` (and the packages the specs name: ``baselines``, ``agents``) as the
driver, and find the checkpoints a spec loads at the same path or inside the installed
package: install the same checkout (``pip install -e ".[ray]"``) on every node. A local
Ray started by :class:`RayBackend` inherits the driver's environment (``PYTHONPATH``)
and working directory, so it runs the driver's code.

**Retries** (``max_retries``, default 2, so at most 3 attempts per episode):

* a lost worker (the process died: a crash, the OOM killer, a node that left) is
  retried by Ray itself (the task's ``max_retries``);
* an episode that raised: :func:`run_job` returns the exception as an error outcome;
  the task turns that outcome into :class:`EpisodeFailedError`, which Ray retries
  (``retry_exceptions``), possibly on another node (a node without a checkpoint file,
  a transient I/O error). A deterministic error costs the failing part of the episode
  ``max_retries + 1`` times.

When the attempts are spent, the episode is returned as an error outcome (the last
attempt's error text, or the lost worker's ``WorkerCrashedError``, plus the number of
attempts), and the study records it in ``errors`` as any failed episode. The others go
on.

**The episode bound** (``episode_timeout``, ``--episode-timeout``): each task runs its
episode under :func:`~crowrow_env.study.timeouts.call_bounded`; an episode past the
bound is returned as ``EpisodeTimeout: ...`` and is not retried (a hung policy would
hang again).

**Ctrl-C or SIGTERM** stops the outstanding tasks (running ones killed, queued ones
dropped; see :meth:`RayBackend._stop`) and ``run_jobs`` raises
:class:`~crowrow_env.study.runner.RunInterrupted` with the finished episodes
(:func:`~crowrow_env.study.signals.stop_signals_as_flag`, as the local pool). The
episodes themselves ignore SIGINT (a local Ray's workers share the terminal's process
group): the driver alone stops them.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from crowrow_env.study.errors import StudySetupError
from crowrow_env.study.runner import EpisodeJob, EpisodeOutcome, one_thread_per_worker
from crowrow_env.study.signals import stop_signals_as_flag
from crowrow_env.study.timeouts import call_bounded, check_timeout

#: The one line that says how to get Ray.
INSTALL_HINT = 'pip install "crowrow-env[ray]"'


class RayNotInstalledError(StudySetupError):
    """``--backend ray`` where ``import ray`` fails; its message ends with the install
    line (:data:`INSTALL_HINT`)."""


class RayStartError(StudySetupError):
    """Ray could not be started, or the cluster at ``address`` could not be joined
    (raised before any episode is submitted)."""


class EpisodeFailedError(Exception):
    """Raised inside a Ray task for an episode that returned an error outcome, so that
    Ray retries it (``retry_exceptions``); ``outcome`` is that attempt's outcome."""

    def __init__(self, outcome: EpisodeOutcome) -> None:
        super().__init__(outcome)
        self.outcome = outcome

    def __str__(self) -> str:
        return (self.outcome.error or "").splitlines()[0] if self.outcome.error else ""


def import_ray() -> Any:
    """``ray``, or :class:`RayNotInstalledError` carrying :data:`INSTALL_HINT`."""
    try:
        import ray
    except ImportError as exc:
        raise RayNotInstalledError(f"--backend ray needs Ray: {INSTALL_HINT}") from exc
    return ray


def _attempt(fn: Callable[[EpisodeJob], EpisodeOutcome], job: EpisodeJob,
             timeout: float | None = None) -> EpisodeOutcome:
    """The body of one Ray task: ``fn(job)`` within ``timeout`` seconds, an error
    outcome raised as :class:`EpisodeFailedError` (for Ray to retry), except a timeout.

    The episode ignores SIGINT: a terminal's Ctrl-C reaches the workers of a local Ray
    too (they share the driver's process group), and the driver alone decides, by
    cancelling the tasks (``force=True``, which does not use SIGINT). Each task asks for
    one CPU and runs its numeric libraries on one thread
    (:func:`~crowrow_env.study.runner.one_thread_per_worker`)."""
    one_thread_per_worker()
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread of the worker: leave the handler alone
        previous = None
    try:
        outcome: EpisodeOutcome = call_bounded(fn, job, timeout)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if not outcome.ok and not (outcome.error or "").startswith("EpisodeTimeout"):
        raise EpisodeFailedError(outcome)
    return outcome


class RayBackend:
    """One Ray task per episode (:mod:`crowrow_env.study.ray_backend`).

    Args:
        address: a running cluster's address (``"HOST:PORT"``, or ``"auto"``) to join;
            None starts a local Ray on this machine with ``num_cpus`` CPUs.
        num_cpus: CPUs of the local Ray (None: all of this machine's); ignored when
            joining a cluster, whose nodes declare their own.
        max_retries: retries per episode after the first attempt, for a lost worker
            and for an episode that raised (>= 0).
        episode_timeout: the bound (s) of each episode, None for none.

    Ray is started (or joined) on the first :meth:`imap_unordered`, and only if it is
    not running in this process already (then the running one is used). Each task asks
    for 1 CPU, so a node runs as many episodes at once as it has CPUs.
    """

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 max_retries: int = 2, episode_timeout: float | None = None) -> None:
        self._ray = import_ray()
        if num_cpus is not None and int(num_cpus) < 1:
            raise ValueError(f"num_cpus must be >= 1, got {num_cpus!r}")
        if int(max_retries) < 0:
            raise ValueError(f"max_retries must be >= 0, got {max_retries!r}")
        self.address = address
        self.num_cpus = None if num_cpus is None else int(num_cpus)
        self.max_retries = int(max_retries)
        self.episode_timeout = check_timeout(episode_timeout)
        self._started = False

    # ------------------------------------------------------------------ cluster
    def start(self) -> None:
        """Start a local Ray, or join ``address``, unless Ray runs in this process."""
        ray = self._ray
        if ray.is_initialized():
            return
        kw: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False,
                                  configure_logging=True, logging_level="warning")
        # ray.init sets its own SIGTERM handler (sys.exit): SIGTERM keeps stopping a study
        # as Ctrl-C does (crowrow_env.study.signals), so the caller's handler is kept
        sigterm = signal.getsignal(signal.SIGTERM)
        try:
            if self.address is not None:
                ray.init(address=self.address, **kw)
            else:
                ray.init(num_cpus=self.num_cpus, **kw)
            if sigterm is not None and threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGTERM, sigterm)
        except Exception as exc:  # noqa: BLE001 - ConnectionError, RuntimeError, ...
            where = f"join the Ray cluster at {self.address}" if self.address is not None \
                else "start a local Ray"
            first = str(exc).strip().splitlines()[:1]
            raise RayStartError(f"could not {where}: {type(exc).__name__}: "
                                f"{first[0] if first else ''}") from exc
        self._started = True

    @property
    def workers(self) -> int:
        """The CPUs Ray has for episodes (the cluster's total once started, else the
        ``num_cpus`` asked for, else 1)."""
        if self._ray.is_initialized():
            return max(1, int(self._ray.cluster_resources().get("CPU", 1)))
        return self.num_cpus or 1

    def close(self) -> None:
        """Shut down the Ray this backend started (a joined cluster keeps running;
        only this driver leaves it)."""
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
        self._started = False

    def __enter__(self) -> RayBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ episodes
    def _failed(self, job: EpisodeJob, exc: BaseException) -> EpisodeOutcome:
        """The error outcome of an episode whose attempts are all spent."""
        attempts = f"(after {self.max_retries + 1} attempt(s) on Ray)"
        cause = getattr(exc, "cause", None)
        if isinstance(cause, EpisodeFailedError):  # the episode raised, every attempt
            last = cause.outcome
            text = last.error or ""
            head, _, rest = text.partition("\n")
            return EpisodeOutcome(job, None, f"{head} {attempts}\n{rest}", last.wall_s,
                                  last.cpu_s)
        first = str(exc).strip().splitlines()[:1]
        return EpisodeOutcome(job, None, f"{type(exc).__name__}: "
                                         f"{first[0] if first else ''} {attempts}")

    def imap_unordered(self, fn: Callable[[EpisodeJob], EpisodeOutcome],
                       items: Sequence[EpisodeJob]) -> Iterator[tuple[int, EpisodeOutcome]]:
        """Submit one task per job and yield ``(index, outcome)`` as each finishes."""
        ray = self._ray
        self.start()
        task = ray.remote(_attempt).options(
            num_cpus=1, max_retries=self.max_retries, retry_exceptions=[EpisodeFailedError])
        pending = {task.remote(fn, item, self.episode_timeout): i
                   for i, item in enumerate(items)}
        try:
            with stop_signals_as_flag() as stop:
                while pending:
                    # a timeout so that a stop signal is seen within a second
                    done, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
                    stop.raise_if_set()
                    for ref in done:
                        i = pending.pop(ref)
                        try:
                            outcome = ray.get(ref)
                        except ray.exceptions.RayError as exc:
                            outcome = self._failed(items[i], exc)
                        yield i, outcome
                        stop.raise_if_set()
        except BaseException:  # a stop signal, or a consumer that stops early
            self._stop(list(pending))
            raise

    def _stop(self, refs: list[Any]) -> None:
        """Stop the outstanding tasks ``refs`` now.

        A Ray this backend started or joined is shut down: a local Ray's processes end,
        and a cluster, seeing this driver leave, kills the workers of its job and drops
        its queued tasks. A Ray the caller started stays up, and each task is cancelled
        (``ray.cancel(force=True)``). Ray 2.x can abort the driver when a cancellation
        meets the reply of a task that is finishing at that moment (a race in its task
        manager, "Tried to complete task that was not pending"); the shutdown path
        cannot meet it."""
        ray = self._ray
        if self._started:
            self.close()
            return
        for ref in refs:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - a task that ended meanwhile
                pass
