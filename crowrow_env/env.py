"""``CropRowEnv``: the row-crop following task as a Gymnasium environment.

The env is the junction of its parts, each chosen by a keyword from a registry: the
observation type (:mod:`crowrow_env.observations`), the feature source
(:mod:`crowrow_env.vision.sensing`), the action type (:mod:`crowrow_env.actions`), the
plant (:mod:`crowrow_env.dynamics`) and the task with its reward (:mod:`crowrow_env.task`),
over a world drawn per episode (:func:`crowrow_env.episode.draw_episode`). The contract
is the class docstring (``help(CropRowEnv)``); docs/env.md has the details.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from crowrow_env.actions import ACTION_TYPES
from crowrow_env.dynamics import DYNAMICS, Dynamics
from crowrow_env.episode import (
    MISCALIBRATE_MODES,
    RANDOM_PARTS,
    SEEDLESS_MAX,
    SPLITS,
    SeedSchedule,
    draw_appearance,
    draw_episode,
)
from crowrow_env.handle import PolicyHandle
from crowrow_env.observations import OBS_TYPES
from crowrow_env.rewards import RewardWeights
from crowrow_env.scenario import Scenario, load_scenario
from crowrow_env.sim.field import Field
from crowrow_env.sim.kinematics import unicycle_to_wheels, wheels_to_unicycle
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.task import TASKS, make_task
from crowrow_env.vision.camera import INVALID, CameraModel, LineFeatures
from crowrow_env.vision.sensing import FEATURE_SOURCES, SampleAndHold

#: The image size (W, H) of the rgb and dict observations when ``image_size`` is None.
RGB_IMAGE_SIZE = (160, 120)
#: The largest image side (pixels) of ``image_size``: a 4096 x 4096 RGB frame is 48 MiB.
MAX_IMAGE_SIDE = 4096
#: The reset ``options`` keys the env knows; any other key is a ValueError (a misspelt
#: option is never ignored without a word). ``start_pose``: (x m, y m, theta rad), the
#: robot's start instead of the drawn one (everything else is drawn as without it): the
#: whole-field task's intervention reset (docs/field.md).
RESET_OPTIONS: tuple[str, ...] = ("start_pose",)
__all__ = ["ACTION_TYPES", "DYNAMICS", "FEATURE_SOURCES", "MISCALIBRATE_MODES", "OBS_TYPES",
           "RANDOM_PARTS", "SEEDLESS_MAX", "SPLITS", "TASKS", "CropRowEnv"]


def _choice(name: str, value: Any, allowed: Any) -> Any:
    if value not in allowed:
        raise ValueError(f"{name}={value!r} is not one of {list(allowed)}")
    return value


def _start_pose(value: Any) -> tuple[float, float, float]:
    """The ``start_pose`` reset option as (x, y, theta) floats, or ValueError."""
    try:
        x, y, th = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"reset option start_pose must be (x, y, theta), got "
                         f"{value!r:.60}") from None
    if not all(map(math.isfinite, (x, y, th))):
        raise ValueError(f"reset option start_pose must be finite, got {value!r:.60}")
    return x, y, th


def _check_reset(seed: Any, options: Any) -> None:
    """ValueError for a reset ``seed`` that is not an integer or None, and for ``options``
    that are not a dict or None or hold a key outside :data:`RESET_OPTIONS`."""
    if seed is not None and (isinstance(seed, (bool, np.bool_))
                             or not isinstance(seed, (int, np.integer))):
        raise ValueError(f"reset seed must be an integer or None, got "
                         f"{type(seed).__name__} {seed!r}")
    if options is not None:
        if not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict or None, got {options!r}")
        unknown = sorted(map(str, set(options) - set(RESET_OPTIONS)))
        if unknown:
            raise ValueError(f"unknown reset options {unknown}; allowed keys: "
                             f"{list(RESET_OPTIONS)}")


class CropRowEnv(gym.Env[Any, Any]):
    """Follow a crop row with a monocular camera (Barbosa et al.; docs/env.md).

    One control step is h = 1 / ``rates.control_hz`` (0.01 s). Camera frames come at
    ``rates.camera_hz`` (30 Hz) with sample-and-hold: between frames the observation
    repeats.

    **Action Space** (``action_type``, :mod:`crowrow_env.actions`): a Box in physical
    units: ``omega`` [omega] rad/s at v = v_d; ``unicycle`` [v, omega]; ``wheels``
    [omega_L, omega_R] rad/s. Out-of-Box actions are clipped; wheel speeds past the 15 rad/s
    limit are saturated; ``info["action_clipped"]`` says either happened. A NaN, infinite,
    wrongly shaped or non-real action raises ValueError.

    **Observation Space** (``obs_type``, :mod:`crowrow_env.observations`): ``features``
    Box float32 (x_v, y_v, theta_v, valid) in the 640x480 camera's pixels and radians;
    ``rgb`` Box uint8 (H, W, 3); ``dict`` both. An invalid frame (no row measured) is
    (0, 0, 0, 0): x_v = theta_v = 0 is also a robot on the row, so read ``valid``.

    **Episode End** (the task, ``env.unwrapped.task``; :mod:`crowrow_env.row_task`):
    ``terminated`` when the robot leaves the row corridor (|cross-track| > row_spacing / 2
    once reached; beyond the start offset + row_spacing / 2 while reaching) or tips over;
    ``truncated`` at the scenario's ``duration`` or ``end_margin`` m before the row's end.
    At the end, ``info["is_success"]``: not terminated, the row reached, and over the
    last ``success.window`` s the RMS cross-track error, the MAD of omega and the plants
    damaged per 100 m below their bounds, and the arc length gained >= 0.8 v_d x the
    window; ``info["success_metrics"]`` holds the measured values.

    **Seeds**: each episode has one seed (``info["episode_seed"]`` at reset), from which
    everything random follows (:func:`~crowrow_env.episode.draw_episode`: field, lag,
    cameras, start, noise, appearance, each its own stream). Under a ``split`` a reset
    seed s maps to lo + s mod n in that block of ``scenario.seeds``, and a seedless reset
    takes the next seed of a permutation of the block (:class:`~crowrow_env.episode.
    SeedSchedule`). ``camera`` is the episode's true camera, ``nominal_camera`` the one
    controllers believe; the scenario's ``miscalibrate`` says which is drawn.
    ``odometry`` is the (v m/s, omega rad/s) applied over the last control step.

    Args:
        scenario: a name in ``configs/scenarios``, a YAML path, a mapping or a
            :class:`~crowrow_env.scenario.Scenario` (default ``"nominal"``).
        scenario_overrides: a nested mapping merged over it before validation.
        obs_type: a key of :data:`~crowrow_env.observations.OBS_TYPES`.
        feature_source: a key of :data:`~crowrow_env.vision.sensing.FEATURE_SOURCES`
            (``geometry``, ``perception``, ``tracked``).
        action_type: a key of :data:`~crowrow_env.actions.ACTION_TYPES`.
        dynamics: a key of :data:`~crowrow_env.dynamics.DYNAMICS` (``pybullet``,
            ``kinematic``).
        task: a key of :data:`~crowrow_env.task.TASKS` (``row``).
        image_size: (W, H) of the rgb observation and the perception input; None:
            :data:`RGB_IMAGE_SIZE` (160x120) where an observation is an image, else 640x480.
        split: None (the reset seed is the episode seed) or a block of
            ``scenario.seeds`` (:data:`~crowrow_env.episode.SPLITS`).
        omega_max: the yaw-rate bound (rad/s, 1.5). v_max: the speed bound (m/s, 3.0).
        reward_weights: a :class:`~crowrow_env.rewards.RewardWeights`.
        robot_spec: a :class:`~crowrow_env.sim.robot.RobotSpec` (default: the scenario's
            row spacing as its track).
        render_mode: ``"rgb_array"`` or None.
        render_scale: the camera frame is composed at this fraction of ``image_size``
            (None: :func:`~crowrow_env.vision.render.default_render_scale`).
        render_backend: ``"tiny"`` (TinyRenderer) or ``"egl"`` (a RuntimeError without
            libEGL).

    A bad keyword value raises ValueError naming the keyword and the allowed values.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self, scenario: str | Scenario | dict[str, Any] = "nominal",
        scenario_overrides: dict[str, Any] | None = None, obs_type: str = "features",
        feature_source: str = "geometry", action_type: str = "omega",
        dynamics: str = "pybullet", task: str = "row",
        image_size: tuple[int, int] | None = None, split: str | None = None,
        omega_max: float = 1.5, v_max: float = 3.0,
        reward_weights: RewardWeights | None = None, robot_spec: RobotSpec | None = None,
        render_mode: str | None = None, render_scale: float | None = None,
        render_backend: str = "tiny",
    ) -> None:
        from crowrow_env.vision.render import BACKENDS

        self.scenario = sc = load_scenario(scenario, scenario_overrides)
        self.obs_type = _choice("obs_type", obs_type, OBS_TYPES)
        self.feature_source = _choice("feature_source", feature_source, FEATURE_SOURCES)
        self.action_type = _choice("action_type", action_type, ACTION_TYPES)
        self.dynamics = _choice("dynamics", dynamics, DYNAMICS)
        self.split = _choice("split", split, SPLITS)
        self.render_mode = _choice("render_mode", render_mode, (None, "rgb_array"))
        if render_scale is not None and not (0.0 < float(render_scale) <= 1.0):
            raise ValueError(f"render_scale must lie in (0, 1] or be None, got {render_scale!r}")
        self.render_scale = render_scale
        self.render_backend = _choice("render_backend", render_backend, BACKENDS)
        self.robot_spec = robot_spec or RobotSpec(track=sc.field.row_spacing)
        self.weights = reward_weights or RewardWeights()
        self.dt = sc.control_dt
        self.metadata = {**self.metadata, "render_fps": int(sc.rates.control_hz)}
        #: the uncalibrated camera; per episode ``camera`` (true) and ``nominal_camera``
        #: (believed) are it or its miscalibrated draw (the scenario's ``miscalibrate``)
        self.base_camera = self.camera = self.nominal_camera = CameraModel()
        observation = OBS_TYPES[obs_type]
        if image_size is None:
            image_size = RGB_IMAGE_SIZE if observation.needs_image else (640, 480)
        W, H = (int(v) for v in image_size)
        if not (8 <= W <= MAX_IMAGE_SIDE and 8 <= H <= MAX_IMAGE_SIDE):
            raise ValueError(f"image_size must be (W, H) with 8 <= W, H <= {MAX_IMAGE_SIDE} "
                             f"pixels, got {image_size!r}")
        self.image_size = (W, H)
        self.omega_max, self.v_max = float(omega_max), float(v_max)
        self.actions = ACTION_TYPES[action_type](self.robot_spec, sc.v_d, self.omega_max,
                                                 self.v_max)
        self.action_space = self.actions.space
        self.observation = observation(self)
        self.observation_space = self.observation.space()
        self.sensor = FEATURE_SOURCES[feature_source](sc, self.image_size)
        self.task = make_task(_choice("task", task, TASKS), sc, self.dt, self.weights,
                              self.omega_max)
        self.seeds = SeedSchedule(None if split is None else getattr(sc.seeds, split))
        self._r, self._d = self.robot_spec.wheel_radius, self.robot_spec.track
        self._needs_image = observation.needs_image or self.sensor.needs_image
        self._feed_odometry = self.sensor.odometry if self.sensor.uses_odometry else None
        self.episode_seed: int | None = None
        self.field: Field | None = None
        self.plant: Dynamics | None = None
        self._renderer: Any = None
        self._clock = SampleAndHold(sc.rates.camera_hz, self.dt)
        self._image = np.zeros((H, W, 3), np.uint8)

    # ------------------------------------------------------------------ reset
    def seed_range(self) -> tuple[int, int]:
        """The inclusive range [lo, hi] of episode seeds under this env's ``split``."""
        return self.seeds.lo, self.seeds.hi

    def field_seed(self, seed: int) -> int:
        """The episode (field) seed of reset ``seed`` under this env's ``split``."""
        return self.seeds.episode_seed(seed)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode. ``seed``: its seed, mapped into the split's block; None: the
        next seed of the env's episode-seed stream. A seed that is not an integer (1.5,
        True, "3") and any ``options`` key not in :data:`RESET_OPTIONS` raise ValueError."""
        _check_reset(seed, options)
        ep = self.seeds.seeded(seed) if seed is not None else self.seeds.next_seed()
        self.episode_seed = ep
        super().reset(seed=ep)
        sc, spec = self.scenario, self.robot_spec
        self.close_world(keep_physics=True)
        draw = draw_episode(sc, self.np_random, self.base_camera)
        self.field, self.lag, pose = draw.field, draw.lag, draw.start
        if options is not None and "start_pose" in options:
            pose = _start_pose(options["start_pose"])
        self.camera, self.nominal_camera = draw.camera, draw.nominal_camera
        w0 = unicycle_to_wheels(sc.v_d, 0.0, spec.wheel_radius, spec.track)
        corridor = self.task.terrain_corridor(self.field, pose, spec.length)
        if self.plant is None:
            self.plant = DYNAMICS[self.dynamics](spec, sc.rates.physics_hz, sc.rates.control_hz)
        self.plant.new_episode(self.field, self.lag, pose, w0, terrain_corridor=corridor)
        if self._needs_image or self.render_mode is not None:
            self._make_renderer(draw.appearance)
        self.sensor.new_episode(self.camera, self.nominal_camera, draw.noise)
        self._clock.reset()
        self.t, self._n_steps, self.distance = 0.0, 0, 0.0
        self._traj_every = max(1, int(round(0.1 / self.dt)))  # top-down trail every 0.1 s
        damaged = self.plant.plants_damaged
        task_info = self.task.reset(self.field, pose, damaged)
        self._trajectory: list[tuple[float, float]] = [pose[:2]]
        self._true, self._meas = INVALID, INVALID
        self._frame(pose)
        v0, omega0 = self.odometry = wheels_to_unicycle(w0[0], w0[1], self._r, self._d)
        info = self._info(pose, w0, v0, omega0, damaged, task_info, False, False, w0)
        info["nominal_camera"] = dataclasses.asdict(self.nominal_camera)
        info["true_camera"] = dataclasses.asdict(self.camera)
        info["lag"] = self.lag
        info["episode_seed"] = ep
        return self.observation.observe(self._meas_obs, self._image), info

    def _make_renderer(self, rng: np.random.Generator) -> None:
        from crowrow_env.vision.render import Renderer

        W, H = self.image_size
        assert self.field is not None
        self._renderer = Renderer(self.field, self.camera.with_resolution(W, H),
                                  draw_appearance(self.scenario.appearance, rng),
                                  render_scale=self.render_scale, backend=self.render_backend)

    # ------------------------------------------------------------------ sensing
    def _frame(self, pose: tuple[float, float, float]) -> None:
        """Take a camera frame: true features, the image if needed, measured features."""
        assert self.plant is not None
        centre, R_cw = self.plant.camera_pose(self.camera, as_arrays=False)
        line = self.task.row_line(pose, self.camera.t_x)
        self._true = INVALID if line is None else self.camera.line_features_3d(
            centre, R_cw, *line)
        if self._needs_image:
            self._image = self._renderer.render(centre, R_cw)
        self._meas = self.sensor.measure(self._true, self._image if self._needs_image
                                         else None, self.t == 0.0)
        # the observation arrays change only at frames: built once here, copied per step
        self._true_obs = self._true.as_observation()
        self._meas_obs = self._meas.as_observation()
        self._primitive = self._meas.primitive if self._meas.valid else self._true.primitive

    def _to_image(self, f: LineFeatures) -> LineFeatures:
        """Features in the 640x480 feature frame, converted to image pixels."""
        return self.sensor.to_image(f)

    # ------------------------------------------------------------------ step
    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        # The hot path (~10k calls/s): plain floats and one dict per step, no numpy
        # except the feature copies (see benchmarks/perf/bench_env.py).
        plant = self.plant
        if plant is None or self.field is None:
            raise RuntimeError("call reset() before step()")
        wl_cmd, wr_cmd, was_clipped = self.actions.to_wheels(action)
        pose, wheels, tipped = plant.step(wl_cmd, wr_cmd)
        self._n_steps += 1
        t = self.t = self._n_steps * self.dt  # no drift from summing dt
        wl, wr = wheels
        v, omega = self.odometry = wheels_to_unicycle(wl, wr, self._r, self._d)
        if self._feed_odometry is not None:  # the tracker's odometry from the wheel speeds
            self._feed_odometry(v, omega, self.dt)
        self.distance += abs(v) * self.dt
        if self._clock.due(t):
            self._frame(pose)
        damaged = plant.plants_damaged
        omega_cmd = (wr_cmd - wl_cmd) * self._r / self._d
        task_info, reward, terminated, truncated = self.task.step(
            t, pose, v, omega, omega_cmd, damaged, self.distance, tipped)
        if self._n_steps % self._traj_every == 0:
            self._trajectory.append(pose[:2])
        info = self._info(pose, wheels, v, omega, damaged, task_info, was_clipped, tipped,
                          (wl_cmd, wr_cmd))
        if terminated or truncated:
            info["is_success"] = self.task.is_success()
            info["success_metrics"] = self.task.success_metrics()
        return (self.observation.observe(self._meas_obs, self._image), reward, terminated,
                truncated, info)

    def _info(self, pose: tuple[float, float, float], wheels: tuple[float, float], v: float,
              omega: float, damaged: int, task_info: dict[str, Any], clipped: bool,
              tipped: bool, commands: tuple[float, float]) -> dict[str, Any]:
        """The per-step ``info`` (built here for both reset and step; plain floats)."""
        return {
            "t": self.t, "pose": pose, "features_true": self._true_obs.copy(),
            "features_measured": self._meas_obs.copy(), "primitive": self._primitive,
            "wheel_speeds": wheels, "v": v, "omega": omega, "plants_damaged": damaged,
            "distance": self.distance, **task_info, "action_clipped": clipped,
            "tipped_over": tipped, "wheel_commands": commands,
        }

    # ------------------------------------------------------------------ render
    def render(self) -> NDArray[np.uint8] | None:
        """The camera view (measured line red, true line cyan, RoI yellow) beside a
        top-down view of the field around the robot and its trajectory."""
        if self.render_mode != "rgb_array" or self.plant is None or self.field is None:
            return None
        import cv2

        from crowrow_env.vision.perception import draw_overlay
        from crowrow_env.vision.render import top_down

        W, H = self.image_size
        img = self._image if self._needs_image else self._renderer.render(
            *self.plant.camera_pose(self.camera))
        roi = getattr(getattr(self.sensor.detector, "debug", None), "roi", None)
        cam_view = draw_overlay(img, self._to_image(self._meas), self._to_image(self._true),
                                roi=roi)
        cam_view = np.asarray(cv2.resize(cam_view, (480, int(round(480 * H / W)))), np.uint8)
        x, y, _ = self.plant.pose()
        top = top_down(self.field, np.asarray(self._trajectory), 240, 480,
                       window=(x - 4.0, x + 8.0, y - 3.0, y + 3.0), damaged=self.plant.damaged)
        h = max(cam_view.shape[0], top.shape[0])
        canvas = np.zeros((h, cam_view.shape[1] + top.shape[1], 3), np.uint8)
        canvas[:cam_view.shape[0], :cam_view.shape[1]] = cam_view
        canvas[:top.shape[0], cam_view.shape[1]:] = top
        return canvas

    def policy_handle(self) -> PolicyHandle:
        """The fair handle a policy's ``from_env`` is given (:mod:`crowrow_env.handle`):
        the current episode's nominal camera, dt, v_d, the spaces, the scenario's name,
        the crops' nominal height and the image size; no path to the truth."""
        return PolicyHandle.of(self)

    def close_world(self, keep_physics: bool = False) -> None:
        """Close the renderer, and the plant unless ``keep_physics`` (``reset`` keeps one
        plant, and so one PyBullet world, for every episode of the env)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self.plant is not None and not keep_physics:
            self.plant.close()
            self.plant = None

    def close(self) -> None:
        self.close_world()

