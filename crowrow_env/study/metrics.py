"""Metrics of Table I and the task metrics beyond it.

Table I (Sec. VI) reports the RMSE of the image errors e_x, e_y, e_theta and the MAD
(mean absolute deviation about the mean) of omega, omega_L, omega_R:

* e_x = x_v - x_v* with x_v* = 0, e_y = y_v - H/2, e_theta = theta_v - 0, over every
  control step whose feature vector is valid (the errors are those the controller
  sees, from the measured features, unless ``source="true"``);
* MAD(u) = mean |u - mean(u)| of the applied signals; the single "omega_L, omega_R"
  entry of Table I is the mean of MAD(omega_L) and MAD(omega_R).

Task metrics use the true row geometry: the signed cross-track error (m) and the
heading error (rad) of the robot against the followed row.

Phase metrics (beyond the paper): ``reach_time`` is the time of the first step whose
primitive is ``"row"`` (Sec. IV-B: the column primitive steers P down the image side
until it reaches the bottom row; NaN if it never does), and the ``steady_`` metrics are
Table I's over the steps at or after ``steady_from`` (the harness uses the second half
of the scenario's duration). They separate the reaching transient from the steady
following. The ``steady_`` metrics are NaN for an episode that never reaches the row
primitive (``reach_time`` NaN: there is no steady following to measure) and for one that
ends before ``steady_from``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray


def rmse(x: ArrayLike) -> float:
    """Root-mean-square of ``x`` (NaN for an empty array)."""
    a = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(a * a))) if a.size else float("nan")


def mad(x: ArrayLike) -> float:
    """Mean absolute deviation about the mean, mean |x - mean(x)| (NaN if empty)."""
    a = np.asarray(x, dtype=float)
    return float(np.mean(np.abs(a - a.mean()))) if a.size else float("nan")


def image_errors(
    features: NDArray[np.floating], H: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(e_x, e_y, e_theta) of the valid rows of an (n, 4) feature array."""
    f = np.asarray(features, dtype=float).reshape(-1, 4)
    f = f[f[:, 3] > 0.5]
    return f[:, 0], f[:, 1] - H / 2.0, f[:, 2]


def table1(trace: Mapping[str, NDArray], H: int, source: str = "measured") -> dict[str, float]:
    """The Table I metrics of one episode's trace.

    ``trace`` needs ``features_measured`` / ``features_true`` (n, 4), ``omega``,
    ``omega_L`` and ``omega_R`` (n,).
    """
    if source not in ("measured", "true"):
        raise ValueError(f"source must be 'measured' or 'true', got {source!r}")
    e_x, e_y, e_th = image_errors(trace[f"features_{source}"], H)
    mad_l, mad_r = mad(trace["omega_L"]), mad(trace["omega_R"])
    return {
        "rmse_x_v": rmse(e_x),
        "rmse_y_v": rmse(e_y),
        "rmse_theta_v": rmse(e_th),
        "mad_omega": mad(trace["omega"]),
        "mad_omega_L": mad_l,
        "mad_omega_R": mad_r,
        "mad_omega_wheels": 0.5 * (mad_l + mad_r),
    }


def task_metrics(trace: Mapping[str, NDArray]) -> dict[str, float]:
    """Cross-track (m) and heading (rad) errors against the true row, and more."""
    ct = np.asarray(trace["cross_track_error"], dtype=float)
    he = np.asarray(trace["heading_error"], dtype=float)
    valid = np.asarray(trace["features_measured"], dtype=float).reshape(-1, 4)[:, 3]
    out = {
        "rms_cross_track": rmse(ct),
        "max_abs_cross_track": float(np.max(np.abs(ct))) if ct.size else float("nan"),
        "rms_heading_error": rmse(he),
        "max_abs_heading_error": float(np.max(np.abs(he))) if he.size else float("nan"),
        "detection_rate": float(np.mean(valid > 0.5)) if valid.size else float("nan"),
    }
    for key in ("plants_damaged", "distance", "is_success"):
        if key in trace:
            out[key] = float(np.asarray(trace[key]).reshape(-1)[-1])
    return out


#: The Table I metrics that :func:`phase_metrics` repeats over the steady phase.
STEADY_KEYS = ("rmse_x_v", "rmse_theta_v", "mad_omega", "mad_omega_wheels")


def phase_metrics(trace: Mapping[str, NDArray], H: int,
                  steady_from: float) -> dict[str, float]:
    """``reach_time`` (s) and Table I over ``t >= steady_from`` (s) (``steady_`` prefix).

    The ``steady_`` metrics are NaN where ``reach_time`` is NaN (the row primitive was
    never reached) or no step lies at or after ``steady_from``.
    """
    if not np.isfinite(steady_from):
        raise ValueError(f"steady_from must be finite (s), got {steady_from!r}")
    t = np.asarray(trace.get("t", []), dtype=float)
    hits = np.flatnonzero(np.asarray(trace.get("primitive", [])) == "row")
    out = {"reach_time": float(t[hits[0]]) if hits.size else float("nan")}
    tail = t >= steady_from - 1e-9
    if hits.size and tail.any():
        cols = {k: np.asarray(trace[k])[tail] for k in
                ("features_measured", "features_true", "omega", "omega_L", "omega_R")}
        steady = table1(cols, H, "measured")
        out.update({f"steady_{k}": steady[k] for k in STEADY_KEYS})
    else:
        out.update({f"steady_{k}": float("nan") for k in STEADY_KEYS})
    return out


def episode_metrics(trace: Mapping[str, NDArray], H: int,
                    steady_from: float | None = None) -> dict[str, float]:
    """Table I (measured features), Table I on the true features (``true_`` prefix),
    the task metrics and, with ``steady_from``, the phase metrics, in one flat dict."""
    out = table1(trace, H, "measured")
    out.update({f"true_{k}": v for k, v in table1(trace, H, "true").items()
                if k.startswith("rmse")})
    out.update(task_metrics(trace))
    if steady_from is not None:
        out.update(phase_metrics(trace, H, steady_from))
    return out
