"""The backend a study command's episodes run on, from its parsed options.

``--backend local`` (``--workers`` processes) or ``--backend ray`` (one Ray task per
episode, on a local Ray or the cluster at ``--address``), each bounded by
``--episode-timeout`` and journalling into ``--out`` (``--resume``:
:mod:`crowrow_env.study.journal`).
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def open_backend(args: argparse.Namespace) -> Iterator[Any]:
    """The episodes' backend of ``--backend``/``--address``/``--workers``, bounded by
    ``--episode-timeout`` and journalling into ``--out`` (``--resume``:
    :mod:`crowrow_env.study.journal`); a Ray started here is shut down on leaving. Bad
    options or a missing Ray: StudySetupError (exit 2, before any episode runs)."""
    from crowrow_env.study.errors import StudySetupError
    from crowrow_env.study.journal import Journal, JournalBackend, command_config, journal_path
    from crowrow_env.study.runner import LocalBackend

    journal = Journal(journal_path(args.out, args.command), args.command,
                      command_config(args), resume=args.resume)
    cache = None
    if getattr(args, "reference_cache", None) is not None:
        from crowrow_env.study.episode_cache import ReferenceCache

        cache = ReferenceCache(args.reference_cache)

    def wrapped(inner: Any) -> Any:
        if cache is not None:
            from crowrow_env.study.episode_cache import CacheBackend

            inner = CacheBackend(inner, cache)
        return JournalBackend(inner, journal)

    if args.backend == "local":
        if args.address is not None:
            raise StudySetupError("--address needs --backend ray")
        yield wrapped(LocalBackend(args.workers, args.episode_timeout))
        return
    from crowrow_env.study.ray_backend import RayBackend

    backend = RayBackend(address=args.address,
                         num_cpus=args.workers if args.address is None else None,
                         episode_timeout=args.episode_timeout)
    try:
        yield wrapped(backend)
    finally:
        backend.close()
