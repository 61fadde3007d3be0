"""Shared fixtures and helpers of the math-core tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from crowrow_env.vision.camera import CameraModel

#: The reference vectors, kept with the tests (60 cases: camera, pose, line, features).
VECTORS = Path(__file__).resolve().parent / "data" / "line_features.json"


@pytest.fixture(scope="session")
def reference_vectors() -> dict:
    """The 60 reference cases of ``tests/data/line_features.json``; a missing file is an
    error, never a skip."""
    with VECTORS.open(encoding="utf-8") as fh:
        data = json.load(fh)
    assert len(data["cases"]) >= 60, f"{VECTORS}: expected >= 60 cases"
    return data


def sample_line(
    cam: CameraModel, rng: np.random.Generator, border: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random robot pose and a ground line (point, direction) seen by ``cam`` whose P
    is (by construction, before checking) on ``border`` ("bottom", "left" or "right").

    The line passes through the ground point imaged at a random point of that border,
    with a random heading; the caller checks the border actually obtained.
    """
    pose = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-np.pi, np.pi)])
    hw, hh = cam.W / 2.0, cam.H / 2.0
    if border == "bottom":
        u, v = rng.uniform(-hw + 2, hw - 2), hh
    else:
        u, v = (hw if border == "right" else -hw), rng.uniform(-hh + 2, hh - 2)
    ray_c = np.array([(u - cam.x_v0) / cam.fx, (v - cam.y_v0) / cam.fy, 1.0])
    ray_r = cam.R_cr.T @ ray_c  # robot frame
    if ray_r[2] >= -1e-3:  # above the horizon: no ground point
        return pose, np.full(2, np.nan), np.array([1.0, 0.0])
    k = -cam.t_z / ray_r[2]
    g_r = cam.t_cr + k * ray_r  # ground point in the robot frame
    c, s = np.cos(pose[2]), np.sin(pose[2])
    g_w = np.array([pose[0] + c * g_r[0] - s * g_r[1], pose[1] + s * g_r[0] + c * g_r[1]])
    phi = rng.uniform(-np.pi, np.pi)
    return pose, g_w, np.array([np.cos(phi), np.sin(phi)])
