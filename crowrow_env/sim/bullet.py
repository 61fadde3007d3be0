"""One private PyBullet DIRECT client per owner: the physics :class:`~crowrow_env.sim.world.World`
and each :class:`~crowrow_env.vision.render.Renderer` connect their own, so several coexist.

PyBullet prints a build banner ("pybullet build time: ...") from C when it is first
imported, once in every process (each evaluation worker too). Every module of the package
takes ``p`` from here, imported with the process's stdout and stderr file descriptors
pointed at the null device, so the terminal keeps only the progress bar and the results.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from types import ModuleType


@contextlib.contextmanager
def quiet_fds() -> Iterator[None]:
    """Send what C code writes to file descriptors 1 and 2 to the null device."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = []
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no usable descriptors (an embedded interpreter): nothing to hide
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        with contextlib.suppress(Exception):  # C stdio buffers go to the null device too
            ctypes.CDLL(None).fflush(None)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


def _import_pybullet() -> ModuleType:
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    with quiet_fds():
        import pybullet
    return pybullet


p = _import_pybullet()


class BulletClient:
    """Owns a ``p.connect(p.DIRECT)`` client: :meth:`_connect` opens it, :meth:`close`
    (idempotent, also on garbage collection) disconnects it."""

    _cid: int = -1

    def _connect(self) -> int:
        self._cid = p.connect(p.DIRECT)
        return self._cid

    @property
    def client_id(self) -> int:
        """The PyBullet client id (-1 once closed)."""
        return self._cid

    def close(self) -> None:
        """Disconnect the client (idempotent)."""
        if self._cid >= 0:
            try:
                p.disconnect(physicsClientId=self._cid)
            except p.error:
                pass
            self._cid = -1

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
