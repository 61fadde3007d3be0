"""The reference cache: analytic episodes kept across leaderboard runs.

An analytic policy's episode (a baseline, the pixels pipeline, the field switcher) is a
pure function of the code, the installed libraries, the env's keywords and the seed:
it has no checkpoint and draws nothing the seed does not decide. ``crowrow leaderboard
--reference-cache DIR`` stores each such episode in ``DIR/episodes.jsonl`` under its
**cache key**, and on a later run reads it back instead of running it. Learned entries
(a run with a checkpoint) and policies from outside the project's packages always run.

**The key** (:func:`cache_key`) is the SHA-256 of the episode's policy spec, env
keywords, seed, episode kind (row or field) and trace flag, together with

* the **code fingerprint** (:func:`code_fingerprint`): the SHA-256 of every file of the
  packages ``crowrow_env``, ``baselines`` and ``agents`` (checkpoints aside) and of the
  shipped scenario files, except the study's reporting modules
  (:data:`REPORTING_MODULES`: statistics, tables, plots, the CLI), which run after the
  episodes and cannot change one;
* the versions of Python and of the libraries an episode runs on (:data:`LIBRARIES`).

Any change to the simulator, the vision, the env, a baseline or a scenario therefore
misses the cache, and the episodes run again. A file that is not one of the reporting
modules counts, so a new module can only cause misses, never a stale hit.

**Format.** One JSON line per episode, as the journal's
(:mod:`crowrow_env.study.journal`), with ``"key"`` for the job's hash; a line that does
not parse, or a record this version of the code does not read, is ignored (the episode
runs again). ``DIR`` is created if missing; a ``DIR`` that is a file, or cannot be
created, is a usage error (exit 2, before any episode).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from crowrow_env.study.errors import StudySetupError
from crowrow_env.study.journal import (
    StoredBackend,
    _arrays,
    _canonical,
    outcome_record,
    stored_outcome,
)
from crowrow_env.study.provenance import package_versions
from crowrow_env.study.runner import Backend, EpisodeJob, EpisodeOutcome

SCHEMA = "crowrow.reference_cache/1"

#: The packages whose files make up the code fingerprint.
PACKAGES = ("crowrow_env", "baselines", "agents")

#: The libraries an episode's numbers can depend on (their versions enter the key).
LIBRARIES = ("numpy", "pybullet", "opencv-python-headless", "gymnasium", "scipy", "torch")

#: Modules of ``crowrow_env.study`` that only report (statistics, tables, plots, the
#: CLI, the journal, this cache): they run after the episodes, so they are left out of
#: the fingerprint. Every other file counts.
REPORTING_MODULES = frozenset({
    "backends.py", "cli.py", "config.py", "episode_cache.py", "errors.py", "figures.py",
    "formatting.py", "html_page.py", "journal.py", "leaderboard.py", "leaderboard_add.py",
    "leaderboard_plot.py", "leaderboard_run.py", "outputs.py", "provenance.py",
    "ranking.py", "report.py", "reproduce.py", "schema.py", "standings.py", "stats.py",
    "sweep.py"})


def _files(root: Path, skip: Callable[[Path], bool]) -> Iterator[Path]:
    for path in sorted(root.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc" \
                and not skip(path):
            yield path


def fingerprint_of(roots: Sequence[tuple[str, Path]],
                   skip: Callable[[Path], bool] = lambda _: False) -> str:
    """SHA-256 over ``(name/relative path, bytes)`` of every file under the named roots
    (``skip``: files to leave out)."""
    h = hashlib.sha256()
    for name, root in roots:
        for path in _files(root, skip):
            h.update(f"{name}/{path.relative_to(root).as_posix()}\0".encode())
            h.update(path.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


def _skipped(path: Path) -> bool:
    parts = path.parts
    if "checkpoints" in parts:  # agents/checkpoints: learned entries never hit the cache
        return True
    return len(parts) >= 2 and parts[-2] == "study" and parts[-1] in REPORTING_MODULES


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """The fingerprint of the code an episode runs (module docstring)."""
    import importlib

    from crowrow_env.scenario import SCENARIO_DIR

    roots = [(name, Path(importlib.import_module(name).__file__ or "").parent)
             for name in PACKAGES]
    return fingerprint_of([*roots, ("scenarios", Path(SCENARIO_DIR))], _skipped)


def cache_key(job: EpisodeJob, fingerprint: str, versions: dict[str, str | None]) -> str:
    """The job's cache key (module docstring); the job's ``tag`` is not part of it, so
    the same episode is found from any track or config."""
    return hashlib.sha256(_canonical({
        "schema": SCHEMA, "code": fingerprint, "versions": versions, "spec": job.spec,
        "env_kwargs": job.env_kwargs, "seed": int(job.seed), "episode": job.episode,
        "keep_trace": bool(job.keep_trace)}).encode()).hexdigest()


@functools.cache
def is_reference(spec: str) -> bool:
    """Whether ``spec``'s episodes may be cached: an analytic policy (no checkpoint)
    defined in one of :data:`PACKAGES`, whose code the fingerprint covers."""
    from crowrow_env.study.provenance import checkpoint_path
    from crowrow_env.study.specs import resolve

    if spec.startswith("ckpt:") or checkpoint_path(spec) is not None:
        return False
    try:
        obj = resolve(spec)
    except ValueError:
        return False
    module = getattr(obj, "__module__", None) or getattr(type(obj), "__module__", "")
    return str(module).split(".")[0] in PACKAGES


class ReferenceCache:
    """The episodes of ``DIR/episodes.jsonl`` by cache key; :meth:`put` appends one."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / "episodes.jsonl"
        if self.folder.exists() and not self.folder.is_dir():
            raise StudySetupError(f"--reference-cache {self.folder}: not a folder")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StudySetupError(f"--reference-cache {self.folder}: cannot be created "
                                  f"({exc.strerror or exc})") from exc
        self.fingerprint = code_fingerprint()
        self.versions = package_versions(LIBRARIES)
        self.entries: dict[str, dict[str, Any]] = {}
        self.broken: str | None = None
        if self.path.is_file():
            for line in self.path.read_bytes().split(b"\n"):
                try:
                    entry = json.loads(line, object_hook=_arrays)
                except (ValueError, UnicodeDecodeError):
                    continue  # a line cut short or not ours: that episode runs again
                if isinstance(entry, dict) and isinstance(entry.get("result"), dict):
                    self.entries[str(entry.get("key"))] = entry

    def key(self, job: EpisodeJob) -> str:
        return cache_key(job, self.fingerprint, self.versions)

    def get(self, job: EpisodeJob) -> EpisodeOutcome | None:
        """The cached outcome of ``job`` (as ``job``'s, with its tag), or None."""
        return stored_outcome(job, self.entries.get(self.key(job)))

    def put(self, outcome: EpisodeOutcome) -> None:
        """Append ``outcome`` (a finished episode with a result)."""
        if outcome.result is None or self.broken is not None:
            return
        key = self.key(outcome.job)
        text = _canonical({"key": key, **outcome_record(outcome)})
        try:
            with self.path.open("a", encoding="utf-8") as fh:
                fh.write(text + "\n")
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            self.broken = exc.strerror or str(exc)
            tqdm.write(f"reference cache {self.path}: cannot be written ({self.broken}); "
                       f"the run goes on without storing its episodes")
            return
        self.entries[key] = json.loads(text, object_hook=_arrays)

    def facts(self, hits: int, stored: int) -> dict[str, Any]:
        return {"dir": str(self.folder), "code_fingerprint": self.fingerprint,
                "hits": int(hits), "stored": int(stored)}


class CacheBackend(StoredBackend):
    """A :class:`~crowrow_env.study.runner.Backend` that yields the cached episodes of
    the reference policies (:func:`is_reference`) without running them, runs the rest
    on ``inner`` and stores the reference episodes it ran."""

    def __init__(self, inner: Backend, cache: ReferenceCache) -> None:
        super().__init__(inner)
        self.cache = cache
        self.hits = 0
        self.stored_count = 0

    @property
    def reference_cache(self) -> dict[str, Any]:
        return self.cache.facts(self.hits, self.stored_count)

    def stored(self, job: EpisodeJob) -> EpisodeOutcome | None:
        done = self.cache.get(job) if is_reference(job.spec) else None
        self.hits += done is not None
        return done

    def finished(self, outcome: EpisodeOutcome) -> None:
        if outcome.ok and is_reference(outcome.job.spec):
            self.cache.put(outcome)
            self.stored_count += 1
