"""The parallel episode runner shared by ``crowrow reproduce`` and ``crowrow leaderboard``.

One episode is one pure function of its :class:`EpisodeJob`: (policy spec, env kwargs,
seed). :func:`run_job` builds the env from the kwargs, resets it with the seed, builds
the policy from its spec and runs to the end; the same job gives the same metrics in
any process (the env draws every random part from the seed). A job holds only plain
data (strings, numbers, tuples, dicts), so it pickles to any worker, and a policy
reaches the worker by its spec string, never as an object.

:func:`run_jobs` maps :func:`run_job` over the jobs through a :class:`Backend` and
returns the outcomes in job order, with a tqdm progress bar. A failed episode is
returned as an :class:`EpisodeOutcome` holding the error text, never raised, so that
it does not lose the others: an exception, a policy's ``SystemExit`` or
``KeyboardInterrupt``, an episode past ``episode_timeout``
(:mod:`crowrow_env.study.timeouts`), a worker process that died
(:mod:`crowrow_env.study.pool`). Only a stop signal (SIGINT, SIGTERM:
:mod:`crowrow_env.study.signals`) stops the run. :class:`LocalBackend` runs in this
process (``workers=1``) or over a spawned process pool; another backend (e.g. Ray, one
task per job) only has to implement :meth:`Backend.imap_unordered`.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from tqdm import tqdm

from crowrow_env.episode import MISCALIBRATE_MODES as MISCALIBRATE_MODES
from crowrow_env.scenario import Scenario
from crowrow_env.study.evaluation import EpisodeResult, evaluate
from crowrow_env.study.signals import StopRequested, stop_signals_raise
from crowrow_env.study.timeouts import call_bounded, check_timeout

# MISCALIBRATE_MODES, the scenario key ``miscalibrate``: ``"belief"`` (the true camera
# is nominal, the controllers believe a camera miscalibrated by the scenario's
# ``miscalibration``; the paper's Table I) or ``"camera"`` (the TRUE camera is drawn
# within the ``miscalibration`` per episode, the controllers believe the nominal one;
# every policy, analytic or learned, then meets the same uncertainty).


def miscalibrate_override(mode: str | None) -> dict[str, Any]:
    """The scenario override for miscalibration ``mode`` (None: the scenario's own).

    Where the scenario has no ``miscalibrate`` key, ``"belief"`` is its only behaviour
    and needs no override; ``"camera"`` is then passed on and the scenario rejects it,
    naming the key (a clear error, not a silent fall-back to ``belief``)."""
    if mode is None:
        return {}
    if mode not in MISCALIBRATE_MODES:
        raise ValueError(f"miscalibrate must be one of {list(MISCALIBRATE_MODES)}, "
                         f"got {mode!r}")
    has_key = "miscalibrate" in {f.name for f in dataclasses.fields(Scenario)}
    if mode == "belief" and not has_key:
        return {}
    return {"miscalibrate": mode}


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to run: everything it depends on, as plain data.

    Attributes:
        spec: the policy spec ``"package.module:Name"``.
        env_kwargs: keyword arguments of ``CropRow-v0`` (scenario, scenario_overrides,
            obs_type, feature_source, dynamics, image_size, ...).
        seed: the reset seed (a test seed of the scenario).
        keep_trace: return the per-step trace (for figures), else drop it.
        tag: free labels carried to the outcome (e.g. the track and scenario).
        episode: how the episode runs (a metric set's ``episode``,
            :mod:`crowrow_env.study.metric_sets`): ``"row"``, one env episode
            (:func:`~crowrow_env.study.evaluation.evaluate`); ``"field"``, one field
            driven with interventions (:func:`crowrow_env.study.field.field_job`).
    """

    spec: str
    env_kwargs: dict[str, Any]
    seed: int
    keep_trace: bool = False
    tag: tuple[str, ...] = ()
    episode: str = "row"


@dataclass
class EpisodeOutcome:
    """What one job gave: its result, or the error text (type, message and traceback),
    and what it cost: ``wall_s`` (s) and ``cpu_s`` (the worker's CPU seconds)."""

    job: EpisodeJob
    result: EpisodeResult | None = None
    error: str | None = field(default=None, repr=False)
    wall_s: float = 0.0
    cpu_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.result is not None


def run_job(job: EpisodeJob) -> EpisodeOutcome:
    """Run one episode; whatever it raises (an exception, or a policy's ``SystemExit``
    or ``KeyboardInterrupt``) is returned in the outcome, not raised. Only a stop
    signal (:class:`~crowrow_env.study.signals.StopRequested`) goes through."""
    import crowrow_env  # noqa: F401  (registers the env ids in a spawned worker)

    t0, c0 = time.perf_counter(), time.process_time()
    try:
        if job.episode == "field":
            from crowrow_env.study.field import field_job

            res = field_job(job.spec, job.env_kwargs, job.seed)
        else:
            (res,) = evaluate(job.spec, seeds=[job.seed], env_kwargs=job.env_kwargs)
    except StopRequested:
        raise
    except BaseException as exc:  # noqa: BLE001 - reported in the outputs' "errors"
        return EpisodeOutcome(job, None,
                              f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}",
                              time.perf_counter() - t0, time.process_time() - c0)
    if not job.keep_trace:
        res.trace = {}
    return EpisodeOutcome(job, res, None, time.perf_counter() - t0, time.process_time() - c0)


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during :func:`run_jobs` (its ``__cause__`` is the
    :class:`~crowrow_env.study.signals.StopRequested` naming the signal, or the
    consumer's KeyboardInterrupt): the workers were stopped; ``outcomes``
    holds the finished episodes (in job order) and ``missing`` the jobs that did not
    finish. A :class:`KeyboardInterrupt`, so a caller that does not handle it still
    stops as on any Ctrl-C."""

    def __init__(self, outcomes: list[EpisodeOutcome], missing: list[EpisodeJob]) -> None:
        super().__init__(f"interrupted: {len(outcomes)} episode(s) finished, "
                         f"{len(missing)} missing")
        self.outcomes = outcomes
        self.missing = missing


#: The thread-count variables of the numeric libraries (OpenMP, MKL, OpenBLAS), set to
#: 1 in each worker process.
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def one_thread_per_worker() -> None:
    """Run this worker's numeric libraries on one thread: the episodes are the
    parallelism. Without it each worker's torch (a learned policy's network) starts one
    intra-op thread per core, which wait for the cores the other workers hold: a CNN
    episode cost up to 13 times its one-thread CPU time (docs/leaderboard.md,
    "Measured time")."""
    for var in THREAD_VARS:
        os.environ[var] = "1"
    torch = sys.modules.get("torch")  # already imported: set it; else the variables do
    if torch is not None:
        torch.set_num_threads(1)


class Backend(Protocol):
    """Where episodes run: yields ``(index, fn(items[index]))`` as each one finishes."""

    def imap_unordered(self, fn: Callable[[EpisodeJob], EpisodeOutcome],
                       items: Sequence[EpisodeJob]) -> Iterator[tuple[int, EpisodeOutcome]]:
        ...


class LocalBackend:
    """This machine: in this process (``workers=1``, with the libraries' own thread
    counts) or over ``workers`` spawned processes, each on one thread
    (:func:`~crowrow_env.study.pool.imap_pool`). ``episode_timeout``: the bound (s) of
    each episode (None: none), see :mod:`crowrow_env.study.timeouts`."""

    name = "local"

    def __init__(self, workers: int = 2, episode_timeout: float | None = None) -> None:
        if int(workers) < 1:
            raise ValueError(f"workers must be >= 1, got {workers!r}")
        self.workers = int(workers)
        self.episode_timeout = check_timeout(episode_timeout)

    def imap_unordered(self, fn: Callable[[EpisodeJob], EpisodeOutcome],
                       items: Sequence[EpisodeJob]) -> Iterator[tuple[int, EpisodeOutcome]]:
        from crowrow_env.study.pool import imap_pool

        if self.workers == 1 or len(items) <= 1:
            with stop_signals_raise():
                for i, item in enumerate(items):
                    yield i, call_bounded(fn, item, self.episode_timeout)
            return
        yield from imap_pool(fn, items, self.workers, self.episode_timeout,
                             lambda job, text: EpisodeOutcome(job, None, text))


def run_jobs(jobs: Sequence[EpisodeJob], workers: int = 2, progress: bool = True,
             desc: str = "episodes", backend: Backend | None = None,
             on_error: Callable[[EpisodeOutcome], None] | None = None
             ) -> list[EpisodeOutcome]:
    """Run every job (on ``backend``, default a :class:`LocalBackend` of ``workers``);
    the outcomes in job order. Failures are reported through ``on_error`` (default: a
    line under the progress bar) as they come. Ctrl-C or SIGTERM stops the workers and
    raises :class:`RunInterrupted` holding the finished outcomes and the missing jobs."""
    backend = backend if backend is not None else LocalBackend(workers)
    jobs = list(jobs)
    outcomes: list[EpisodeOutcome | None] = [None] * len(jobs)
    stream = backend.imap_unordered(run_job, jobs)
    try:
        with tqdm(total=len(jobs), desc=desc, unit="episode", disable=not progress) as bar:
            for i, outcome in stream:
                outcomes[i] = outcome
                if not outcome.ok:
                    if on_error is not None:
                        on_error(outcome)
                    else:
                        first = (outcome.error or "").splitlines()[:1]
                        tqdm.write(f"episode {outcome.job.spec} seed {outcome.job.seed} "
                                   f"failed: {first[0] if first else ''}")
                bar.update()
    except KeyboardInterrupt as exc:
        close = getattr(stream, "close", None)
        if close is not None:
            close()  # stops the workers (LocalBackend) if the generator is still open
        raise RunInterrupted([o for o in outcomes if o is not None],
                             [j for j, o in zip(jobs, outcomes) if o is None]) from exc
    return [o for o in outcomes if o is not None]
