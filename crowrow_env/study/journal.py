"""The episode journal of a study command, and ``--resume``.

Every study command (``reproduce``, ``evaluate``, ``sweep``, ``leaderboard``) appends
each finished episode to ``<command>.journal.jsonl`` in its ``--out`` folder, one JSON
line per episode, written and flushed to the disk as the episode finishes. With
``--resume`` the episodes already journalled with a result are not run again: their
outcomes are read back (metrics, per-step trace, CPU seconds), so the command writes
the same tables as a run that was never interrupted (all but the wall times).

**Format.** The first line is the header ``{"journal": "crowrow.journal/1", "command",
"config", "config_hash"}``: ``config`` holds the command's options that decide its
episodes (policies, scenario, seeds, duration, ...; for an option naming a file, e.g.
a scenario YAML or a leaderboard config, also the SHA-256 of its content), not those
that only say where and how they run (``--workers``, ``--backend``, ``--address``,
``--out``, ``--episode-timeout``, ``--no-progress``, ``--resume``), and not the code's
commit. Each further line is one episode: ``{"job": the job's hash, "spec", "seed",
"tag", "result", "error", "wall_s", "cpu_s"}``; the job's hash is the SHA-256 of its
spec, env kwargs, seed, trace flag and tag (:func:`job_key`), and arrays are stored
exactly (``{"__ndarray__": dtype, "shape", "data"}``).

**Resume rules.** A journal whose command or config differs from this run's is refused
(:class:`JournalError`, one line naming the first difference, exit 2, before any
episode). An episode journalled with an error, or with a result record this version of
the code does not read, is run again. A last line cut short (the
process was killed while writing it) is dropped. Without ``--resume`` a run starts a new
journal, replacing the folder's previous one. If the journal cannot be written (a full
disk), one line says so and the run goes on without it.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from crowrow_env.study.errors import StudySetupError
from crowrow_env.study.evaluation import EpisodeResult
from crowrow_env.study.runner import Backend, EpisodeJob, EpisodeOutcome

SCHEMA = "crowrow.journal/1"

#: Options that say where and how the episodes run, not which: left out of the config.
RUNTIME_OPTIONS = frozenset({"workers", "backend", "address", "out", "no_progress",
                             "resume", "episode_timeout", "reference_cache", "command",
                             "_run"})


class JournalError(StudySetupError):
    """A journal that ``--resume`` cannot use (another command or config, a broken
    line); one line naming why."""


def journal_path(out: str | Path, command: str) -> Path:
    """The journal of ``command`` in folder ``out``."""
    return Path(out) / f"{command}.journal.jsonl"


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=_plain)


def _plain(value: Any) -> Any:
    """JSON for what :mod:`json` does not know: paths, tuples' kin, numpy values."""
    if isinstance(value, np.ndarray):
        return {"__ndarray__": str(value.dtype), "shape": list(value.shape),
                "data": value.ravel().tolist()}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (Path, os.PathLike)):
        return os.fspath(value)
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"cannot journal a {type(value).__name__}")


def _arrays(obj: dict[str, Any]) -> Any:
    if "__ndarray__" in obj:
        return np.asarray(obj["data"], dtype=obj["__ndarray__"]).reshape(obj["shape"])
    return obj


def job_key(job: EpisodeJob) -> str:
    """The job's hash: SHA-256 of its spec, env kwargs, seed, trace flag and tag."""
    return hashlib.sha256(_canonical({
        "spec": job.spec, "env_kwargs": job.env_kwargs, "seed": int(job.seed),
        "keep_trace": bool(job.keep_trace), "tag": list(job.tag)}).encode()).hexdigest()


def command_config(args: argparse.Namespace) -> dict[str, Any]:
    """The options of a parsed study command that decide its episodes (module
    docstring), JSON-ready; an option naming an existing file adds ``<option>_sha256``,
    the hash of its content."""
    config: dict[str, Any] = {}
    for key, value in sorted(vars(args).items()):
        if key in RUNTIME_OPTIONS or callable(value):
            continue
        config[key] = json.loads(_canonical(value))
        if isinstance(value, (str, Path)) and str(value) and Path(value).is_file():
            config[f"{key}_sha256"] = hashlib.sha256(Path(value).read_bytes()).hexdigest()
    return config


def _option(key: str) -> str:
    return "SPEC" if key == "specs" else "--" + key.removesuffix("_sha256").replace("_", "-") \
        + (" (the file's content)" if key.endswith("_sha256") else "")


def _difference(theirs: Mapping[str, Any], ours: Mapping[str, Any]) -> str:
    for key in sorted(set(theirs) | set(ours)):
        if theirs.get(key) != ours.get(key):
            return f"{_option(key)} is {theirs.get(key)!r} there, {ours.get(key)!r} here"
    return "its config hash differs"


class Journal:
    """The journal of one command run (module docstring): :meth:`open` reads a journal
    to resume, or starts a new one; :meth:`record` appends an episode; :attr:`done` maps
    the job hashes journalled with a result to their outcomes' data."""

    def __init__(self, path: str | Path, command: str, config: Mapping[str, Any],
                 resume: bool = False) -> None:
        self.path = Path(path)
        self.command = command
        self.config = dict(config)
        self.config_hash = hashlib.sha256(_canonical(self.config).encode()).hexdigest()
        self.resume = bool(resume)
        self.done: dict[str, dict[str, Any]] = {}
        self.opened = False
        self.broken: str | None = None  # why the journal is no longer written

    @property
    def header(self) -> dict[str, Any]:
        return {"journal": SCHEMA, "command": self.command, "config": self.config,
                "config_hash": self.config_hash}

    def open(self) -> Journal:
        """Read the journal to resume (``resume`` and the file exists), checking that
        it is this command's and config's, or start a new one. Idempotent."""
        if self.opened:
            return self
        self.opened = True
        if self.resume and self.path.is_file():
            self._read()
            return self
        if self.resume:
            tqdm.write(f"--resume: no journal at {self.path}; running every episode")
        self._write(_canonical(self.header) + "\n", mode="w")
        return self

    def _read(self) -> None:
        raw = self.path.read_bytes()
        lines = raw.split(b"\n")
        good = 0  # bytes of whole lines read
        for n, line in enumerate(lines, 1):
            last = n == len(lines)
            if last and not line:
                break
            try:
                entry = json.loads(line, object_hook=_arrays)
            except (ValueError, UnicodeDecodeError) as exc:
                if last:  # cut short by a kill while it was written: dropped
                    break
                raise JournalError(f"--resume: {self.path} line {n} is not a journal "
                                   f"entry ({exc}); run without --resume to start again") \
                    from exc
            good += len(line) + 1
            if n == 1:
                self._check_header(entry)
            elif isinstance(entry, dict) and entry.get("result") is not None:
                self.done[str(entry.get("job"))] = entry
        if good < len(raw):
            with self.path.open("r+b") as fh:
                fh.truncate(good)

    def _check_header(self, head: Any) -> None:
        why = f"--resume: {self.path} is not a journal a run of this config can resume"
        if not isinstance(head, dict) or head.get("journal") != SCHEMA:
            raise JournalError(f"{why}: its first line is not a {SCHEMA} header")
        if head.get("command") != self.command:
            raise JournalError(f"{why}: it was written by `crowrow {head.get('command')}`, "
                               f"not `crowrow {self.command}`")
        if head.get("config_hash") != self.config_hash:
            raise JournalError(f"{why}: {_difference(head.get('config') or {}, self.config)}"
                               f"; run without --resume to start again, or use another --out")

    def _write(self, text: str, mode: str = "a") -> None:
        if self.broken is not None:
            return
        try:
            with self.path.open(mode, encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            self.broken = exc.strerror or str(exc)
            tqdm.write(f"journal {self.path}: cannot be written ({self.broken}); the run "
                       f"goes on without it (--resume will not find these episodes)")

    def record(self, outcome: EpisodeOutcome) -> None:
        """Append ``outcome``'s episode."""
        job = outcome.job
        self._write(_canonical({"job": job_key(job), "tag": list(job.tag),
                                **outcome_record(outcome)}) + "\n")

    def outcome(self, job: EpisodeJob) -> EpisodeOutcome | None:
        """The journalled outcome of ``job`` (with a result), or None."""
        return stored_outcome(job, self.done.get(job_key(job)))


def outcome_record(outcome: EpisodeOutcome) -> dict[str, Any]:
    """An outcome as the JSON record the journal and the reference cache store: spec,
    seed, result (every field of the EpisodeResult), error, wall_s, cpu_s."""
    job, res = outcome.job, outcome.result
    return {"spec": job.spec, "seed": int(job.seed),
            "result": None if res is None else {f.name: getattr(res, f.name)
                                                for f in dataclasses.fields(res)},
            "error": outcome.error, "wall_s": outcome.wall_s, "cpu_s": outcome.cpu_s}


def stored_outcome(job: EpisodeJob, entry: Mapping[str, Any] | None) -> EpisodeOutcome | None:
    """``job``'s outcome from a stored record with a result (None: no record, or one
    this version of the code does not read, so the episode runs again)."""
    if entry is None:
        return None
    try:
        result = EpisodeResult(**entry["result"])
    except TypeError:  # a result record of another version of the code: run it again
        return None
    return EpisodeOutcome(job, result, None, float(entry.get("wall_s") or 0.0),
                          float(entry.get("cpu_s") or 0.0))


class StoredBackend:
    """The base of the backends that yield some episodes from a store without running
    them (:meth:`stored`) and run the others on ``inner``, handing each finished one to
    :meth:`finished`. Their other attributes (``name``, ``workers``, ...) are
    ``inner``'s."""

    def __init__(self, inner: Backend) -> None:
        self.inner = inner

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def stored(self, job: EpisodeJob) -> EpisodeOutcome | None:
        raise NotImplementedError

    def finished(self, outcome: EpisodeOutcome) -> None:
        """An episode ``inner`` ran (nothing by default)."""

    def imap_unordered(self, fn: Callable[[EpisodeJob], EpisodeOutcome],
                       items: Sequence[EpisodeJob]) -> Iterator[tuple[int, EpisodeOutcome]]:
        todo = []
        for i, item in enumerate(items):
            done = self.stored(item)
            if done is None:
                todo.append(i)
            else:
                yield i, done
        if not todo:
            return
        for j, outcome in self.inner.imap_unordered(fn, [items[i] for i in todo]):
            self.finished(outcome)
            yield todo[j], outcome


class JournalBackend(StoredBackend):
    """A :class:`~crowrow_env.study.runner.Backend` that journals every finished episode
    of ``inner`` and, resuming, yields the journalled ones without running them."""

    def __init__(self, inner: Backend, journal: Journal) -> None:
        super().__init__(inner)
        self.journal = journal
        self.resumed = 0  # the episodes yielded from the journal, not run

    def imap_unordered(self, fn: Callable[[EpisodeJob], EpisodeOutcome],
                       items: Sequence[EpisodeJob]) -> Iterator[tuple[int, EpisodeOutcome]]:
        self.journal.open()
        yield from super().imap_unordered(fn, items)

    def stored(self, job: EpisodeJob) -> EpisodeOutcome | None:
        done = self.journal.outcome(job)
        self.resumed += done is not None
        return done

    def finished(self, outcome: EpisodeOutcome) -> None:
        self.journal.record(outcome)
