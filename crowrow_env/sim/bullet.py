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
from collections.abc import Iterator, Sequence
from types import ModuleType

import numpy as np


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

_Py_DecRef = ctypes.pythonapi.Py_DecRef
_Py_DecRef.argtypes = [ctypes.py_object]
_Py_DecRef.restype = None


def _distinct_objects(arrays: dict[str, Sequence]) -> list[object]:
    """The sequences of ``arrays`` and the rows of the per-vertex ones, each once."""
    seen: dict[int, object] = {}
    for name, seq in arrays.items():
        seen.setdefault(id(seq), seq)
        if name != "indices":
            for row in seq:
                seen.setdefault(id(row), row)
    return list(seen.values())


def create_mesh_visual_shape(cid: int, vertices: Sequence, indices: Sequence,
                             normals: Sequence | None = None, uvs: Sequence | None = None,
                             **kw: object) -> int:
    """``p.createVisualShape(p.GEOM_MESH, vertices=..., indices=...)`` without its leak.

    PyBullet (3.2.7, ``pybullet.c``) takes two references to each of the ``vertices``,
    ``indices``, ``normals`` and ``uvs`` sequences and to each of their rows
    (``PySequence_GetItem`` without ``Py_DECREF``) and never gives them back, so every
    mesh passed as lists stays alive for the life of the process: with a new field per
    episode, an rgb env grew by ~300 KB per reset (docs/reliability.md). Here the
    reference counts of those objects (each distinct object once) are read before and
    after the call, and only the excess is released, so a PyBullet that does not leak
    is left alone.

    Args:
        cid: the PyBullet client.
        vertices: (n, 3) vertex positions (m): a list of 3-lists (an array is
            converted to one: PyBullet would leak row views it makes itself).
        indices: triangle vertex indices, a flat sequence of 3k ints.
        normals: optional (n, 3) unit vertex normals.
        uvs: optional (n, 2) texture coordinates.
        **kw: passed on to ``p.createVisualShape`` (``rgbaColor``, ``meshScale``, ...).

    Returns:
        The visual shape id.
    """
    arrays = {k: v if isinstance(v, (list, tuple)) else np.asarray(v).tolist()
              for k, v in (("vertices", vertices), ("indices", indices), ("normals", normals),
                           ("uvs", uvs)) if v is not None}
    objs = _distinct_objects(arrays)
    before = [sys.getrefcount(o) for o in objs]
    try:
        return p.createVisualShape(p.GEOM_MESH, physicsClientId=cid, **arrays, **kw)
    finally:
        # measured exactly as before (a zip or enumerate would hold one more reference)
        after = [sys.getrefcount(o) for o in objs]
        for k in range(len(objs)):
            for _ in range(after[k] - before[k]):
                _Py_DecRef(objs[k])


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
