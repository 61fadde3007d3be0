"""The study's errors: what the ``crowrow`` commands turn into an exit status.

* :class:`StudySetupError`: a study that cannot start (exit 2, one line, before any
  episode runs);
* :class:`~crowrow_env.config.ConfigError` (also ``LeaderboardConfigError``,
  ``ScenarioError``, ``AgentConfigError``): a config file or mapping that is invalid
  (exit 2, one line naming the file and the key);
* :class:`StudyInterrupted`: Ctrl-C during a study, after its finished episodes were
  written (exit 130).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from crowrow_env.config import ConfigError

__all__ = ["ConfigError", "StudyInterrupted", "StudySetupError"]


class StudySetupError(ValueError):
    """A study that cannot start: an unknown policy spec or scenario, too many seeds, an
    ``--out`` that cannot be written."""


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during a study: the finished episodes were written (``written``) as a
    table marked ``incomplete`` that names the ``missing`` episodes."""

    def __init__(self, message: str, written: list[Path], missing: list[dict[str, Any]]):
        super().__init__(message)
        self.message, self.written, self.missing = message, written, missing

    @classmethod
    def after(cls, finished: int, total: int, missing: list[dict[str, Any]],
              written: list[Path], table_path: Path | None) -> StudyInterrupted:
        """The error of a run stopped with ``finished`` of ``total`` episodes done, its
        incomplete table written to ``table_path`` (None: nothing written)."""
        where = (f"the table (marked incomplete, naming the {len(missing)} missing) is in "
                 f"{table_path}" if table_path is not None else "nothing written")
        return cls(f"interrupted: {finished} of {total} episode(s) finished; {where}",
                   written, missing)
