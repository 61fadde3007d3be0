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
from crowrow_env.vision.sensing import NOISE_MODES, SampleAndHold, noisy_features

if TYPE_CHECKING:  # SB3 imports torch (1.6 s); the harness needs the protocol for types only
    from stable_baselines3.common.type_aliases import PolicyPredictor


_SCENARIO = Scenario()
_ROBOT = RobotSpec()


@dataclass
class HarnessConfig:
    """Closed-loop settings of :func:`run_closed_loop`.

    The defaults are those of a default :class:`~crowrow_env.scenario.Scenario` (the
    paper's v_d = 1.5 m/s, h = 0.01 s, a 30 Hz camera, 60 s) and of
    :class:`~crowrow_env.sim.robot.RobotSpec` (wheel radius, track and wheel-speed
    limit), so they cannot drift apart; :meth:`from_scenario` takes them all from a
    scenario and a robot spec. ``start_pose`` (x, y in m, theta in rad, with the row
    along the x axis through the origin) defaults to 1 m left of the row, heading along
    it, which puts P on the right image column.

    Attributes:
        v_d: forward speed (m/s). duration: simulated time (s).
        control_dt: control period h (s). camera_hz: feature rate (Hz), sample-and-hold.
        lag: wheel-speed lag lambda of D(s) = 1 / (lambda s + 1) (s).
        noise_px, noise_rad: feature noise (std of P, px; of theta_v, rad).
        noise_mode: ``"along_border"`` or ``"isotropic"`` (:mod:`crowrow_env.vision.sensing`).
        wheel_radius, track: r and d (m). wheel_speed_max: |wheel speed| limit (rad/s).
    """

    v_d: float = _SCENARIO.v_d
    duration: float = _SCENARIO.duration
    control_dt: float = _SCENARIO.control_dt
    camera_hz: float = _SCENARIO.rates.camera_hz
    lag: float = 0.0
    noise_px: float = _SCENARIO.noise.px
    noise_rad: float = _SCENARIO.noise.rad
    noise_mode: str = _SCENARIO.noise.mode
    start_pose: tuple[float, float, float] = (0.0, 1.0, 0.0)
    wheel_radius: float = _ROBOT.wheel_radius
    track: float = _ROBOT.track
    wheel_speed_max: float = _ROBOT.wheel_speed_limit

    def __post_init__(self) -> None:
        for name in ("v_d", "duration", "control_dt", "camera_hz", "wheel_radius", "track",
                     "wheel_speed_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"HarnessConfig.{name} must be finite and > 0, got {value!r}")
        for name in ("lag", "noise_px", "noise_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"HarnessConfig.{name} must be finite and >= 0, got {value!r}")
        if self.noise_mode not in NOISE_MODES:
            raise ValueError(f"HarnessConfig.noise_mode must be one of {list(NOISE_MODES)}, "
                             f"got {self.noise_mode!r}")
        if len(self.start_pose) != 3 or not all(math.isfinite(v) for v in self.start_pose):
            raise ValueError(f"HarnessConfig.start_pose must be 3 finite numbers (x, y, "
                             f"theta), got {self.start_pose!r}")

    @classmethod
    def from_scenario(cls, scenario: str | Scenario | dict[str, Any] = "paper",
                      robot_spec: RobotSpec | None = None, lag: float | None = None,
                      **overrides: Any) -> HarnessConfig:
        """The settings of a scenario (a name, path, mapping or Scenario) and a robot.

        v_d, duration, h, the camera rate, the noise and the start pose (the scenario's
        ``start`` x, y, theta, without jitter) come from the scenario; r, d and the
        wheel-speed limit from ``robot_spec`` (default :class:`RobotSpec`). The harness
        runs one lag: ``lag`` (s), by default the middle of the scenario's lag range.
        ``overrides`` set any field afterwards.
        """
        sc = load_scenario(scenario)
        spec = robot_spec if robot_spec is not None else RobotSpec()
        lo, hi = sc.lag
        base: dict[str, Any] = {
            "v_d": sc.v_d, "duration": sc.duration, "control_dt": sc.control_dt,
            "camera_hz": float(sc.rates.camera_hz),
            "lag": 0.5 * (lo + hi) if lag is None else float(lag),
            "noise_px": sc.noise.px, "noise_rad": sc.noise.rad, "noise_mode": sc.noise.mode,
            "start_pose": (sc.start.x, sc.start.y, sc.start.theta),
            "wheel_radius": spec.wheel_radius, "track": spec.track,
            "wheel_speed_max": spec.wheel_speed_limit,
        }
        unknown = set(overrides) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown HarnessConfig fields {sorted(unknown)}")
        return cls(**{**base, **overrides})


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
            camera_clock.held = noisy_features(true, cam, cfg.noise_px, cfg.noise_rad, rng,
                                                  cfg.noise_mode)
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
