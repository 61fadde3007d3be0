"""A kinematic closed-loop harness: the paper's loop without a simulator.

The plant is the unicycle of Eq. (1), integrated exactly, driven through lagged
(D(s) = 1/(lambda s + 1)) and saturated wheel speeds; the features are the exact
projection of a straight row line by the TRUE camera, taken at the camera rate with
sample-and-hold and corrupted by feature noise; the policy runs at the control rate.
The env's ``dynamics="kinematic"`` uses the same parts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from crowrow_env.sim.kinematics import KinematicRobot, unicycle_to_wheels, wrap_angle
from crowrow_env.study.trace import TraceRecorder
from crowrow_env.vision.camera import CameraModel
from crowrow_env.vision.sensing import SampleAndHold, noisy_features


class PolicyPredictor(Protocol):
    """Stable-Baselines3's ``PolicyPredictor`` protocol."""

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[Any], Any]: ...


@dataclass
class HarnessConfig:
    """Closed-loop settings (the paper's: v_d = 1.5 m/s, h = 0.01 s, 30 Hz, 60 s)."""

    v_d: float = 1.5
    duration: float = 60.0
    control_dt: float = 0.01
    camera_hz: float = 30.0
    lag: float = 0.0
    noise_px: float = 0.0
    noise_rad: float = 0.0
    start_pose: tuple[float, float, float] = (0.0, 1.0, 0.0)
    wheel_radius: float = 0.2
    track: float = 0.75
    wheel_speed_max: float = 20.0




def run_closed_loop(
    policy: PolicyPredictor,
    camera: CameraModel | None = None,
    config: HarnessConfig | None = None,
    seed: int = 0,
    row_point: tuple[float, float] = (0.0, 0.0),
    row_direction: tuple[float, float] = (1.0, 0.0),
) -> dict[str, NDArray]:
    """Run ``policy`` on a straight row seen by the TRUE ``camera``; returns the trace.

    The policy's action is ``[omega]``; v = v_d. The trace has the env's ``info`` keys
    plus t, x, y, theta, omega_L, omega_R (see :mod:`crowrow_env.study.trace`).
    """
    cam = camera if camera is not None else CameraModel()
    cfg = config if config is not None else HarnessConfig()
    rng = np.random.default_rng(seed)
    d = np.asarray(row_direction, float) / np.linalg.norm(row_direction)
    p0 = np.asarray(row_point, float)
    row_heading = math.atan2(d[1], d[0])
    robot = KinematicRobot(cfg.wheel_radius, cfg.track, cfg.wheel_speed_max, cfg.lag,
                           cfg.control_dt)
    robot.reset(cfg.start_pose, unicycle_to_wheels(cfg.v_d, 0.0, cfg.wheel_radius, cfg.track))
    camera_clock = SampleAndHold(cfg.camera_hz, cfg.control_dt)
    recorder = TraceRecorder()
    n_steps = int(round(cfg.duration / cfg.control_dt))
    episode_start = np.array([True])
    distance = 0.0
    for i in range(n_steps):
        t = i * cfg.control_dt
        pose = robot.pose.copy()
        true = cam.line_features(pose, p0, d)
        if camera_clock.due(t):
            camera_clock.held = noisy_features(true, cam, cfg.noise_px, cfg.noise_rad, rng)
        measured = camera_clock.held
        obs = measured.as_observation()
        action, _ = policy.predict(obs, None, episode_start, True)
        episode_start = np.array([False])
        omega_cmd = float(np.asarray(action).reshape(-1)[0])
        wl, wr = unicycle_to_wheels(cfg.v_d, omega_cmd, cfg.wheel_radius, cfg.track)
        v, w = robot.step(wl, wr)
        distance += abs(v) * cfg.control_dt
        rel = pose[:2] - p0
        info = {
            "cross_track_error": float(d[0] * rel[1] - d[1] * rel[0]),
            "heading_error": wrap_angle(pose[2] - row_heading),
            "features_true": true.as_observation(),
            "features_measured": obs,
            "primitive": measured.primitive if measured.valid else true.primitive,
            "wheel_speeds": tuple(robot.wheel_speeds),
            "v": v,
            "omega": w,
            "distance": distance,
        }
        recorder.add(t, pose, info)
    return recorder.arrays()
