"""Per-step records of an episode, collected from the env's ``info`` (or the harness's)
into arrays that :mod:`crowrow_env.study.metrics` and the figures read."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: ``info`` keys copied into a trace, one row per control step.
INFO_KEYS = (
    "cross_track_error", "heading_error", "features_true", "features_measured",
    "primitive", "v", "omega", "plants_damaged", "distance",
)


class TraceRecorder:
    """Collects one episode: ``add(t, pose, info)`` per step, then ``arrays()``."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def add(self, t: float, pose: NDArray[np.floating] | tuple[float, float, float],
            info: Mapping[str, Any]) -> None:
        row = {k: info[k] for k in INFO_KEYS if k in info}
        row["t"] = float(t)
        row["x"], row["y"], row["theta"] = (float(v) for v in pose)
        wl, wr = info["wheel_speeds"]
        row["omega_L"], row["omega_R"] = float(wl), float(wr)
        self.rows.append(row)

    def arrays(self) -> dict[str, NDArray]:
        """The trace as a dict of arrays (``features_*`` have shape (n, 4))."""
        if not self.rows:
            return {}
        out: dict[str, NDArray] = {}
        for key in self.rows[0]:
            vals = [r[key] for r in self.rows]
            out[key] = np.array(vals) if key == "primitive" else np.asarray(vals, dtype=float)
        return out
