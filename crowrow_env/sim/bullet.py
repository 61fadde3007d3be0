"""One private PyBullet DIRECT client per owner: the physics :class:`~crowrow_env.sim.world.World`
and each :class:`~crowrow_env.vision.render.Renderer` connect their own, so several coexist."""

from __future__ import annotations

import pybullet as p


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
