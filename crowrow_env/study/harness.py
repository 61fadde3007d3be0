"""A kinematic closed-loop harness: the paper's loop without a simulator.

The plant is the unicycle of Eq. (1), integrated exactly, driven through lagged
(D(s) = 1/(lambda s + 1)) and saturated wheel speeds; the features are the exact
projection of a straight row line by the TRUE camera, taken at the camera rate with
sample-and-hold and corrupted by feature noise; the policy runs at the control rate.
The env's ``dynamics="kinematic"`` uses the same parts.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from crowrow_env.scenario import Scenario, load_scenario
from crowrow_env.sim.kinematics import KinematicRobot, unicycle_to_wheels, wrap_angle
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.study.trace import TraceRecorder
from crowrow_env.vision.camera import CameraModel
from crowrow_env.vision.sensing import SampleAndHold, apply_noise

if TYPE_CHECKING:  # SB3 imports torch (1.6 s); the harness needs the protocol for types only
    from stable_baselines3.common.type_aliases import PolicyPredictor


@dataclass(frozen=True)
class HarnessConfig:
    """Closed-loop settings of :func:`run_closed_loop`: a scenario's record and a robot's,
    plus the one lag and the start pose the harness runs.

    The harness reads from ``scenario`` v_d (m/s), the duration (s), h = 1 / control_hz
    (s), the camera rate (Hz, sample-and-hold) and the feature noise (``noise``: px, rad
    and mode, :mod:`crowrow_env.vision.sensing`); from ``robot`` the wheel radius r and
    track d (m) and the wheel-speed limit (rad/s). :meth:`from_scenario` takes the lag
    and the start pose from the scenario too.

    Attributes:
        scenario: a :class:`~crowrow_env.scenario.Scenario` (default: the default one,
            the paper's v_d = 1.5 m/s, h = 0.01 s, a 30 Hz camera, 60 s, no noise).
        robot: a :class:`~crowrow_env.sim.robot.RobotSpec` (default: the default one).
        lag: wheel-speed lag lambda of D(s) = 1 / (lambda s + 1) (s).
        start_pose: x, y (m), theta (rad), with the row along the x axis through the
            origin; by default 1 m left of the row heading along it, which puts P on the
            right image column.
    """

    scenario: Scenario = dataclasses.field(default_factory=Scenario)
    robot: RobotSpec = dataclasses.field(default_factory=RobotSpec)
    lag: float = 0.0
    start_pose: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, Scenario) or not isinstance(self.robot, RobotSpec):
            raise ValueError(f"HarnessConfig.scenario and .robot must be a Scenario and a "
                             f"RobotSpec, got {type(self.scenario).__name__} and "
                             f"{type(self.robot).__name__}")
        if not (math.isfinite(self.lag) and self.lag >= 0):
            raise ValueError(f"HarnessConfig.lag must be finite and >= 0, got {self.lag!r}")
        if len(self.start_pose) != 3 or not all(math.isfinite(v) for v in self.start_pose):
            raise ValueError(f"HarnessConfig.start_pose must be 3 finite numbers (x, y, "
                             f"theta), got {self.start_pose!r}")

    @classmethod
    def from_scenario(cls, scenario: str | Scenario | dict[str, Any] = "paper",
                      robot_spec: RobotSpec | None = None, lag: float | None = None,
                      start_pose: tuple[float, float, float] | None = None,
                      **overrides: Any) -> HarnessConfig:
        """The settings of a scenario (a name, path, mapping or Scenario) and a robot.

        ``overrides`` are scenario keys (e.g. ``v_d=2.5, noise={"px": 2.0}``) merged over
        the scenario (:func:`~crowrow_env.scenario.load_scenario`). The harness runs one
        lag: ``lag`` (s), by default the middle of the scenario's lag range; it starts at
        ``start_pose``, by default the scenario's ``start`` x, y, theta (no jitter).
        ``robot_spec`` defaults to :class:`RobotSpec`.
        """
        sc = load_scenario(scenario, overrides or None)
        lo, hi = sc.lag
        return cls(sc, robot_spec if robot_spec is not None else RobotSpec(),
                   0.5 * (lo + hi) if lag is None else float(lag),
                   (sc.start.x, sc.start.y, sc.start.theta) if start_pose is None
                   else start_pose)


def run_closed_loop(
    policy: PolicyPredictor,
    camera: CameraModel | None = None,
    config: HarnessConfig | None = None,
    seed: int = 0,
    row_point: tuple[float, float] = (0.0, 0.0),
    row_direction: tuple[float, float] = (1.0, 0.0),
) -> dict[str, NDArray[Any]]:
    """Run ``policy`` on a straight row seen by the TRUE ``camera``; returns the trace.

    The policy's action is ``[omega]``; v = v_d. The trace has the env's ``info`` keys
    plus t, x, y, theta, omega_L, omega_R (see :mod:`crowrow_env.study.trace`).
    """
    cam = camera if camera is not None else CameraModel()
    cfg = config if config is not None else HarnessConfig()
    sc, spec, noise = cfg.scenario, cfg.robot, cfg.scenario.noise
    dt, v_d = sc.control_dt, sc.v_d
    r, track = spec.wheel_radius, spec.track
    rng = np.random.default_rng(seed)
    d = np.asarray(row_direction, float) / np.linalg.norm(row_direction)
    p0 = np.asarray(row_point, float)
    row_heading = math.atan2(d[1], d[0])
    robot = KinematicRobot(r, track, spec.wheel_speed_limit, cfg.lag, dt)
    robot.reset(cfg.start_pose, unicycle_to_wheels(v_d, 0.0, r, track))
    camera_clock = SampleAndHold(sc.rates.camera_hz, dt)
    recorder = TraceRecorder()
    n_steps = int(round(sc.duration / dt))
    episode_start = np.array([True])
    distance = 0.0
    for i in range(n_steps):
        t = i * dt
        pose = robot.pose.copy()
        true = cam.line_features(pose, p0, d)
        if camera_clock.due(t):
            camera_clock.held = apply_noise(true, cam, noise, rng)
        measured = camera_clock.held
        obs = measured.as_observation()
        action, _ = policy.predict(obs, None, episode_start, True)
        episode_start = np.array([False])
        omega_cmd = float(np.asarray(action).reshape(-1)[0])
        wl, wr = unicycle_to_wheels(v_d, omega_cmd, r, track)
        v, w = robot.step(wl, wr)
        distance += abs(v) * dt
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
