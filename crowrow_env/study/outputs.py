"""Result files that are never lost and never half-written.

Every study command (``reproduce``, ``evaluate``, ``sweep``, ``leaderboard``) writes its
results through this module:

* :func:`check_out_dir` is called before the first episode: an ``--out`` that is a
  file, lies under a file, or cannot be written is an :class:`OutputDirError` (a
  one-line usage error, exit 2), not a traceback after the whole study has run;
* :func:`atomic_write` writes a file to a temporary file in the same folder and moves
  it into place with :func:`os.replace` (atomic on POSIX and Windows), so a reader, or
  an interrupted or failed write, never sees a half-written file; :func:`atomic_write_text`
  and :func:`atomic_savefig` are its two uses (text, a matplotlib figure). The file gets
  the mode a plain ``open`` gives under the process's umask (0644 under umask 022),
  not the temporary file's 0600;
* :class:`OutputSet` keeps a folder's outputs one consistent set: the outputs of an
  earlier run of the same command that this run does not write (e.g. ``fig6.png`` when
  this run has no trace) are removed, and :meth:`OutputSet.summary` says what was
  replaced and what was removed. Files that no crowrow command writes are never touched;
* :func:`write_output_set` writes the whole set into a staging folder inside ``--out``
  first and moves the files into place only once every one is written: a write that
  fails (a full disk: ENOSPC) leaves the previous run's set as it was, and is one
  :class:`OutputWriteError` (the command prints one line and exits 1).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any


class OutputDirError(ValueError):
    """An output folder that cannot hold the results (raised before any episode runs)."""


class OutputWriteError(OSError):
    """The results could not be written (e.g. the disk is full); the folder holds the
    previous run's outputs, untouched. Its message is one line naming the folder."""


def umask_mode() -> int:
    """The mode of a new file under the process's umask (``0o666 & ~umask``)."""
    mask = os.umask(0o022)  # reading the umask means setting it: set it back at once
    os.umask(mask)
    return 0o666 & ~mask


def check_out_dir(out: str | Path) -> Path:
    """Make sure ``out`` is (or can be created as) a writable folder; returns it.

    The folder is created (with its parents) and a probe file is written in it and
    removed, which is the only test that holds for every user (root included) and file
    system (read-only mounts, ``/proc``). Raises :class:`OutputDirError` naming the path
    and the reason."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"--out {out}: exists and is not a folder")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise OutputDirError(f"--out {out}: {parent} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".crowrow-probe-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputDirError(f"--out {out}: not writable ({exc.strerror or exc})") from exc
    return out


def atomic_write(path: str | Path, write: Callable[[Path], Any]) -> Path:
    """Write ``path`` atomically: ``write(tmp)`` fills a temporary file in the same
    folder (same suffix, so that e.g. matplotlib infers the format), which then replaces
    ``path`` in one :func:`os.replace`. On any error (or Ctrl-C) the temporary file is
    removed and ``path`` keeps its previous content."""
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                                    dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, umask_mode())  # mkstemp's file is 0600
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def atomic_savefig(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """``fig.savefig(path, **kwargs)``, atomically (:func:`atomic_write`)."""
    fmt = kwargs.pop("format", None) or Path(path).suffix.lstrip(".") or None
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, **kwargs))


class OutputSet:
    """The outputs of one command in one folder.

    ``names`` are every file name the command may write there. Create the set before
    writing (it records which of them exist), :meth:`add` each file written, then
    :meth:`finish`: the earlier outputs this run did not write are removed, so the folder
    holds one run's results only."""

    def __init__(self, out: str | Path, names: Iterable[str]) -> None:
        self.out = Path(out)
        self.names = tuple(names)
        self.before = {n for n in self.names if (self.out / n).is_file()}
        self.written: list[Path] = []
        self.removed: list[Path] = []

    def add(self, path: Path) -> Path:
        self.written.append(Path(path))
        return Path(path)

    def finish(self) -> list[Path]:
        """Remove the earlier outputs not written by this run; returns the written paths."""
        mine = {p.name for p in self.written}
        for name in sorted(self.before - mine):
            (self.out / name).unlink(missing_ok=True)
            self.removed.append(self.out / name)
        return self.written

    @property
    def replaced(self) -> list[Path]:
        return [p for p in self.written if p.name in self.before]

    def summary(self) -> str:
        """``replaced a, b; removed c (not written by this run)``, or ``""``."""
        parts = []
        if self.replaced:
            parts.append("replaced " + ", ".join(p.name for p in self.replaced))
        if self.removed:
            parts.append("removed " + ", ".join(p.name for p in self.removed)
                         + " (earlier outputs this run does not write)")
        return "; ".join(parts)


def write_output_set(out: str | Path | None, names: Iterable[str],
                     write: Callable[[OutputSet], list[Path]],
                     written: list[Path] | None = None,
                     notes: list[str] | None = None) -> list[Path]:
    """Write one command's outputs into ``out`` (nothing if None) as one set.

    ``write(outputs)`` writes them into ``outputs.out`` (a staging folder inside
    ``out``) and returns the paths; once it has returned, each file is moved into
    ``out`` (a rename: no disk space needed) and the earlier outputs of ``names`` this
    run did not write are removed (:class:`OutputSet`). ``written``, if given, receives
    the final paths, and ``notes`` the set's :meth:`~OutputSet.summary` (the earlier
    outputs replaced or removed), if any. A write that fails with an OSError leaves
    ``out``'s earlier outputs untouched and raises :class:`OutputWriteError`."""
    if out is None:
        return []
    out = Path(out)
    names = tuple(names)
    staging: Path | None = None
    try:
        out.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".crowrow-staging-", dir=out))
        staged = OutputSet(staging, names)
        write(staged)
        outputs = OutputSet(out, names)
        for path in staged.written:
            os.replace(path, out / path.name)
            outputs.add(out / path.name)
        files = outputs.finish()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise OutputWriteError(f"could not write the results into {out}: {reason}; the "
                               f"folder keeps its previous outputs") from exc
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
    if written is not None:
        written.extend(files)
    if notes is not None and outputs.summary():
        notes.append(outputs.summary())
    return files
