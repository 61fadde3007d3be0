"""The baselines follow the row with PERCEPTION features (rendered 640x480 frames, the
RowDetector) on the nominal scenario, in the env with kinematic dynamics.

Each run is 18 s of the first nominal test field (start ~0.15 m off the row, 1.5 m/s,
the env's 30 Hz camera): ~8 s per run on one core, so with ``pytest -n 2`` the file
takes ~10-20 s. Bounds were measured (see each test) and are asserted with a margin of
about 1.5x, not loosened to the corridor.
"""

from __future__ import annotations

import functools

import cv2
import gymnasium as gym
import numpy as np
import pytest

import crowrow_env  # noqa: F401
from crowrow_env.study.evaluation import make_policy

DURATION = 18.0
TAIL_S = 8.0
POLICIES = {"UVC": "baselines.uvc:UVC", "RIBVS": "baselines.ribvs:RIBVS",
            "IBVS": "baselines.ibvs:IBVS"}


@functools.cache
def _run(name: str, seed: int = 0) -> dict[str, np.ndarray | bool]:
    cv2.setNumThreads(1)
    env = gym.make("crowrow_env:CropRow-v0", scenario="nominal", feature_source="perception",
                   image_size=(640, 480), dynamics="kinematic", split="dev",
                   scenario_overrides={"duration": DURATION})
    try:
        obs, info = env.reset(seed=seed)
        pol = make_policy(POLICIES[name], env)
        start = np.array([True])
        ct, meas, true, t = [], [], [], []
        term = trunc = False
        while not (term or trunc):
            a, _ = pol.predict(obs, None, start, True)
            start = np.array([False])
            obs, _, term, trunc, info = env.step(np.asarray(a, np.float32).reshape(-1))
            ct.append(info["cross_track_error"])
            meas.append(info["features_measured"])
            true.append(info["features_true"])
            t.append(info["t"])
        return {"ct": np.array(ct), "meas": np.array(meas), "true": np.array(true),
                "t": np.array(t), "terminated": bool(term),
                "is_success": bool(info.get("is_success", False))}
    finally:
        env.close()


def _tail(r: dict) -> np.ndarray:
    return r["t"] >= r["t"][-1] - TAIL_S


# measured on seed 0 (640x480, kinematic), RMS over the last 8 s: UVC 0.0092 m / 2.50 px,
# RIBVS 0.0084 m / 3.21 px, IBVS 0.0075 m / 2.90 px (seeds 1, 2: 0.004-0.009 m,
# 1.7-2.4 px); the bounds are ~1.5x the seed-0 values.
@pytest.mark.parametrize(("name", "rms_ct_max", "rms_x_v_max"),
                         [("UVC", 0.014, 3.8), ("RIBVS", 0.013, 4.8), ("IBVS", 0.012, 4.4)])
def test_follows_the_row_with_perception(name: str, rms_ct_max: float,
                                         rms_x_v_max: float) -> None:
    r = _run(name)
    assert not r["terminated"], "left the corridor"
    assert r["t"][-1] >= DURATION - 0.02
    assert r["is_success"]
    tail = _tail(r)
    rms_ct = float(np.sqrt(np.mean(r["ct"][tail] ** 2)))
    assert rms_ct < rms_ct_max, rms_ct
    # the measured features drive x_v and theta_v to 0 (row primitive) over the tail
    m = r["meas"][tail]
    assert np.all(m[:, 3] == 1.0)
    assert float(np.sqrt(np.mean(m[:, 0] ** 2))) < rms_x_v_max
    # detection never drops while the row is in view (true valid)
    in_view = r["true"][:, 3] == 1.0
    assert np.mean(r["meas"][in_view, 3] == 1.0) >= 0.99
