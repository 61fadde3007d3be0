"""``CropRowEnv``: the row-crop following task as a Gymnasium environment.

One control step is h = 1 / control_hz (0.01 s). Camera frames are taken at
``camera_hz`` (30 Hz) with sample-and-hold; between frames the observation repeats.

Arguments (all keyword; ``scenario`` fills the rest):

* ``scenario``: a name in ``configs/scenarios`` or a YAML path (default ``"nominal"``);
  ``scenario_overrides``: a nested mapping merged over it before validation.
* ``obs_type``: ``"features"`` (Box float32 (x_v, y_v, theta_v, valid), in pixels of the
  640x480 camera and radians; see *Invalid frames* below), ``"rgb"`` (uint8 HxWx3 camera
  image) or ``"dict"`` (both, keys ``"features"`` and ``"rgb"``).
* ``feature_source``: ``"geometry"`` (the default: the exact projection of the true row
  line by the true camera at its actual 3-D pose, plus the scenario's noise),
  ``"perception"`` (:class:`~crowrow_env.vision.perception.RowDetector` on the rendered
  image, frame by frame) or ``"tracked"`` (that detector inside
  :class:`~crowrow_env.vision.tracking.RowTracker`, a Kalman filter on the row's ground
  line predicted from the wheel odometry, v and omega, between frames).
* ``action_type``: ``"omega"`` ([omega] rad/s, v = v_d), ``"unicycle"`` ([v, omega]) or
  ``"wheels"`` ([omega_L, omega_R] rad/s). Actions outside the Box are clipped to it,
  and an action whose wheel speeds exceed the wheels' limit (15 rad/s) is saturated by
  the robot: ``info["action_clipped"]`` is True whenever the applied action differs from
  the command, for either reason. A NaN or infinite action, or one that is not real
  numbers (complex, str, object, the string ``"0.1"``), raises ValueError.
* ``dynamics``: ``"pybullet"`` (default) or ``"kinematic"``.
* ``image_size``: (W, H) of the rgb observation and of the perception input
  (default (160, 120) for ``obs_type`` rgb/dict, (640, 480) for perception only).
* ``split``: None (the reset seed is the episode seed), ``"train"`` or ``"test"`` (every
  episode seed lies in the scenario's disjoint ``seeds.train`` / ``seeds.test`` range;
  see *Seeds* below).
* ``omega_max`` (1.5 rad/s), ``v_max`` (3.0 m/s): action bounds.
* ``reward_weights``: a :class:`~crowrow_env.rewards.RewardWeights`.
* ``render_mode``: ``"rgb_array"`` or None.
* ``render_scale``: the camera frame is composed at this fraction of ``image_size`` and
  upscaled (None: :func:`~crowrow_env.vision.render.default_render_scale`: 0.5 above 400 px
  wide, so 640x480 is composed at 320x240; 0.75 from 101 to 400 px, so 160x120 at
  120x90; 1.0 below; pass 1.0 for full-resolution plant rasterisation).
* ``render_backend``: ``"tiny"`` (PyBullet's TinyRenderer, the default) or ``"egl"``
  (its EGL plugin where the machine has libEGL; a clear RuntimeError otherwise).

**Invalid frames.** When the row line is not in view (or perception finds no row), the
feature observation is ``(0, 0, 0, 0)``: x_v = 0 and theta_v = 0 are exactly the
values of a robot on the row (zero image error), and ONLY the fourth entry, the
``valid`` flag (1.0 valid, 0.0 invalid), tells the two apart. A policy must read the
flag (the baselines do); a learner should get invalid frames mapped to a sentinel
first (an observation wrapper does that). ``info["features_true"]`` follows the same
convention.

**Seeds.** Each episode has one seed, ``info["episode_seed"]`` at reset (also
``env.unwrapped.episode_seed``), from which everything random in it follows:
``reset(seed=s)`` uses ``s`` mapped into the split's range (``lo + s mod n``, the
identity on the default ranges' own seeds; ``s`` itself without a split), and a
seedless reset (as SB3's vectorised envs make after the first) takes the next seed of an
episode-seed stream, seeded by the last seeded reset: a random permutation of the
split's range, so under ``split="train"`` EVERY episode is a train field, none repeats
within n episodes, and none is ever a test field. Without a split a seedless reset draws
from [0, 2**31 - 1]. A seedless episode is the episode that ``reset(seed=episode_seed)``
gives without a split (and on its own split with the default ranges).

Randomness: ``reset(seed=...)`` seeds ``np_random``, from which each random part of an
episode (:data:`RANDOM_PARTS`: field, lag, camera miscalibration, start jitter, feature
noise, appearance) gets its own stream; so a scenario variant that fixes one part (e.g.
``lag: [0.3, 0.3]``) draws the others exactly as the original, for paired comparisons.

Cameras. ``env.unwrapped.camera`` is the TRUE camera of the episode: the geometry
features, the rendered images and so the perception features all come from it, and the
features are in its 640x480 pixels (principal point and image size are never
miscalibrated). ``env.unwrapped.nominal_camera`` is what the controllers believe (the
baselines' ``from_env`` and the perception's ground fit use it). The scenario's
``miscalibrate`` picks which of the two is drawn, per episode, within the scenario's
``miscalibration`` (each of f, alpha_x, alpha_y, t_x, t_z, psi scaled by U[1 - p, 1 + p]):
``"belief"`` (default, Table I: true = ``CameraModel()``, belief drawn) or ``"camera"``
(true drawn, belief = ``CameraModel()``; a learned agent, which uses no camera model, then
meets the same 20% uncertainty as the analytic laws). Both draw from the same stream, so
the same seed gives the same factors in either mode. At reset ``info["nominal_camera"]``
and ``info["true_camera"]`` hold both as dicts.

Episode end (:class:`~crowrow_env.task.RowTask`, ``env.unwrapped.task``): ``terminated``
when the robot leaves the row corridor (|cross-track| > row_spacing / 2 after having been
inside it, or, while still reaching it, beyond its start offset plus row_spacing / 2) or
tips over; ``truncated`` at the scenario's duration or ``end_margin`` metres before the
end of the row. ``info["is_success"]`` (at the end) is true when the episode was not
terminated, the row was reached, and over the last ``success.window`` s (10 s): the RMS
cross-track error < ``success.rms_cross_track`` (0.1 m), the MAD of the applied omega <
``success.mad_omega`` (0.2 rad/s) and the plants damaged per 100 m driven <
``success.damage_per_100m`` (20). The last two fail a sustained oscillation (a limit
cycle that weaves about the row with the wheels on it) that the RMS bound alone passes.
``info["success_metrics"]`` (at the end) holds the three measured values.

Reset ``info``: every per-step key (``t``, ``pose``, ``cross_track_error``,
``heading_error``, ``features_true``, ``features_measured``, ``primitive``,
``wheel_speeds``, ``v``, ``omega``, ``plants_damaged``, ``distance``, ``arc_length``,
``reward_terms`` (each term 0.0), ``action_clipped``, ``tipped_over``,
``wheel_commands``), plus ``nominal_camera``, ``true_camera``, ``lag`` and
``episode_seed``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from crowrow_env.dynamics import KinematicDynamics, PyBulletDynamics
from crowrow_env.handle import PolicyHandle
from crowrow_env.rewards import RewardWeights, reward_terms
from crowrow_env.scenario import Scenario, load_scenario
from crowrow_env.sim.field import Field, generate_field
from crowrow_env.sim.kinematics import unicycle_to_wheels, wheels_to_unicycle, wrap_angle
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.task import RowTask
from crowrow_env.vision.camera import INVALID, CameraModel, LineFeatures, rescale_features
from crowrow_env.vision.sensing import SampleAndHold, noisy_features

OBS_TYPES = ("features", "rgb", "dict")
FEATURE_SOURCES = ("geometry", "perception", "tracked")
ACTION_TYPES = ("omega", "unicycle", "wheels")
DYNAMICS = ("pybullet", "kinematic")
SPLITS = (None, "train", "test")
#: The random parts of an episode, each drawn from its own stream (see ``reset``).
RANDOM_PARTS = ("field", "lag", "camera", "start", "noise", "appearance")
#: The largest image side (pixels) of ``image_size``: a 4096 x 4096 RGB frame is 48 MiB.
MAX_IMAGE_SIDE = 4096
#: The reset ``options`` keys the env knows; it uses none of them today, and any other
#: key is a ValueError (a misspelt option is never ignored without a word).
RESET_OPTIONS: tuple[str, ...] = ()
_REAL_KINDS = frozenset("fiu")  # numpy dtype kinds of a real action: float, int, uint

#: Seedless resets without a split draw episode seeds in [0, SEEDLESS_MAX].
SEEDLESS_MAX = 2**31 - 1
#: Ranges up to this many seeds are walked as random permutations by seedless resets.
PERMUTED_MAX = 1 << 22
_SEED_STREAM_TAG = 0x5EED  # keeps the episode-seed stream apart from np_random's


def _choice(name: str, value: Any, allowed: tuple) -> Any:
    if value not in allowed:
        raise ValueError(f"{name}={value!r} is not one of {list(allowed)}")
    return value


class CropRowEnv(gym.Env):
    """Follow the middle crop row with a monocular camera (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        scenario: str | Scenario | dict[str, Any] = "nominal",
        scenario_overrides: dict[str, Any] | None = None,
        obs_type: str = "features",
        feature_source: str = "geometry",
        action_type: str = "omega",
        dynamics: str = "pybullet",
        image_size: tuple[int, int] | None = None,
        split: str | None = None,
        omega_max: float = 1.5,
        v_max: float = 3.0,
        reward_weights: RewardWeights | None = None,
        robot: RobotSpec | None = None,
        render_mode: str | None = None,
        render_scale: float | None = None,
        render_backend: str = "tiny",
    ) -> None:
        self.scenario = load_scenario(scenario, scenario_overrides)
        self.obs_type = _choice("obs_type", obs_type, OBS_TYPES)
        self.feature_source = _choice("feature_source", feature_source, FEATURE_SOURCES)
        self.action_type = _choice("action_type", action_type, ACTION_TYPES)
        self.dynamics_name = _choice("dynamics", dynamics, DYNAMICS)
        self.split = _choice("split", split, SPLITS)
        self.render_mode = _choice("render_mode", render_mode, (None, "rgb_array"))
        if render_scale is not None and not (0.0 < float(render_scale) <= 1.0):
            raise ValueError(f"render_scale must lie in (0, 1] or be None, got {render_scale!r}")
        self.render_scale = render_scale
        from crowrow_env.vision.render import BACKENDS

        self.render_backend = _choice("render_backend", render_backend, BACKENDS)
        self.spec_robot = robot or RobotSpec(track=self.scenario.field.row_spacing)
        self.weights = reward_weights or RewardWeights()
        sc = self.scenario
        self.dt = sc.control_dt
        self.metadata = {**self.metadata, "render_fps": int(sc.rates.control_hz)}
        #: the uncalibrated camera, the paper's; per episode, ``camera`` (the true one,
        #: whose 640x480 pixels the features are in) and ``nominal_camera`` (what the
        #: controllers believe) are it or its miscalibrated draw (``miscalibrate``)
        self.base_camera = CameraModel()
        self.camera = self.nominal_camera = self.base_camera
        if image_size is None:
            image_size = (160, 120) if obs_type != "features" else (640, 480)
        W, H = (int(v) for v in image_size)
        if not (8 <= W <= MAX_IMAGE_SIDE and 8 <= H <= MAX_IMAGE_SIDE):
            raise ValueError(f"image_size must be (W, H) with 8 <= W, H <= {MAX_IMAGE_SIDE} "
                             f"pixels, got {image_size!r}")
        self.image_size = (W, H)
        self.omega_max, self.v_max = float(omega_max), float(v_max)
        wmax = self.spec_robot.wheel_speed_limit
        if action_type == "omega":
            self.action_space = spaces.Box(-self.omega_max, self.omega_max, (1,), np.float32)
        elif action_type == "unicycle":
            self.action_space = spaces.Box(np.array([0.0, -self.omega_max], np.float32),
                                           np.array([self.v_max, self.omega_max], np.float32))
        else:
            self.action_space = spaces.Box(-wmax, wmax, (2,), np.float32)
        self._act_lo = self.action_space.low.astype(float).tolist()
        self._act_hi = self.action_space.high.astype(float).tolist()
        self._act_shape = self.action_space.shape
        self._act_omega = action_type == "omega"
        self._wmax = float(wmax)
        self._r, self._d = self.spec_robot.wheel_radius, self.spec_robot.track
        self._half_spacing = 0.5 * self.scenario.field.row_spacing
        self.task = RowTask(sc, self.dt)  # termination, truncation, success
        self._seed_stream: np.random.Generator | None = None
        self._order: NDArray[np.int64] | None = None  # the seedless resets' permutation
        self._next = 0
        self.episode_seed: int | None = None
        cam = self.camera
        big = 4.0 * max(cam.W, cam.H)
        feat_space = spaces.Box(np.array([-big, -big, -math.pi, 0.0], np.float32),
                                np.array([big, big, math.pi, 1.0], np.float32))
        rgb_space = spaces.Box(0, 255, (H, W, 3), np.uint8)
        self.observation_space = {"features": feat_space, "rgb": rgb_space,
                                  "dict": spaces.Dict({"features": feat_space,
                                                       "rgb": rgb_space})}[obs_type]
        self._needs_image = obs_type != "features" or feature_source != "geometry"
        self.field: Field | None = None
        self._dyn: KinematicDynamics | PyBulletDynamics | None = None
        self._renderer: Any = None
        self._detector: Any = None
        self._clock = SampleAndHold(sc.rates.camera_hz, self.dt)
        self._image = np.zeros((H, W, 3), np.uint8)

    # ------------------------------------------------------------------ reset
    def seed_range(self) -> tuple[int, int]:
        """The inclusive range [lo, hi] of episode seeds under this env's ``split``."""
        if self.split is None:
            return 0, SEEDLESS_MAX
        lo, hi = getattr(self.scenario.seeds, self.split)
        return int(lo), int(hi)

    def field_seed(self, seed: int) -> int:
        """The episode (field) seed used for reset ``seed`` under this env's ``split``:
        the seed itself without a split, else ``lo + seed mod (hi - lo + 1)`` in the
        split's range."""
        if self.split is None:
            return int(seed)
        lo, hi = self.seed_range()
        return lo + int(seed) % (hi - lo + 1)

    def _next_episode_seed(self) -> int:
        """The seed of a seedless reset, from the env's episode-seed stream: the next
        element of a random permutation of the split's range (a new one after all n were
        used, so no seed repeats within n episodes); for a range over
        :data:`PERMUTED_MAX` seeds (no split), a uniform draw from it."""
        if self._seed_stream is None:  # no seeded reset yet: entropy, as gymnasium's
            self._seed_stream = np.random.default_rng()
        lo, hi = self.seed_range()
        n = hi - lo + 1
        if n > PERMUTED_MAX:
            return lo + int(self._seed_stream.integers(n))
        if self._order is None or self._next >= n:
            self._order, self._next = self._seed_stream.permutation(n).astype(np.int64), 0
        self._next += 1
        return lo + int(self._order[self._next - 1])

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode. ``seed``: its seed, mapped into the split's range
        (:meth:`field_seed`); None: the next seed of the env's episode-seed stream, in
        the split's range too (see the module docstring). ``info["episode_seed"]``.
        A seed that is not an integer (1.5, True, "3") and any ``options`` key not in
        :data:`RESET_OPTIONS` raise ValueError."""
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
        if seed is not None:
            ep = self.field_seed(seed)
            # the stream of the later seedless resets' episode seeds, apart from the
            # episode's own np_random (reseeded with each episode seed)
            self._seed_stream = np.random.default_rng([ep, _SEED_STREAM_TAG])
            self._order = None
        else:
            ep = self._next_episode_seed()
        self.episode_seed = ep
        super().reset(seed=ep)
        # one independent stream per random part, all drawn from np_random: changing one
        # part of a scenario (say, fixing lambda) leaves the other parts' draws unchanged
        r = dict(zip(RANDOM_PARTS, (np.random.default_rng(int(k)) for k in
                                    self.np_random.integers(2**63, size=len(RANDOM_PARTS)))))
        sc = self.scenario
        self.close_world(keep_physics=True)
        self.field = generate_field(sc.field, r["field"])
        lo, hi = sc.lag
        self.lag = float(r["lag"].uniform(lo, hi)) if hi > lo else float(lo)
        base = self.base_camera
        drawn = base.miscalibrated(sc.miscalibration, r["camera"]) if sc.miscalibration > 0 \
            else base
        if sc.miscalibrate == "camera":  # the true camera is off, the belief nominal
            self.camera, self.nominal_camera = drawn, base
        else:  # "belief": the true camera is nominal, the belief off
            self.camera, self.nominal_camera = base, drawn
        pose = self._draw_start(r["start"])
        spec = self.spec_robot
        w0 = unicycle_to_wheels(sc.v_d, 0.0, spec.wheel_radius, spec.track)
        ct0, _, self._s = self.field.track(pose[:2])
        if self.dynamics_name == "pybullet":
            # the ground under every place the robot can reach before it is terminated
            # (|cross-track| beyond |ct0| + half the spacing), with a margin
            corridor = abs(ct0) + self._half_spacing + spec.length + 1.0
            if isinstance(self._dyn, PyBulletDynamics):  # one world for every episode
                self._dyn.new_field(self.field, self.lag, terrain_corridor=corridor)
            else:
                self._dyn = PyBulletDynamics(self.field, spec, sc.rates.physics_hz,
                                             sc.rates.control_hz, self.lag,
                                             terrain_corridor=corridor)
        else:
            self._dyn = KinematicDynamics(self.field, spec, sc.rates.control_hz, self.lag)
        self._dyn.reset(pose, w0)
        self._noise_rng = r["noise"]
        if self._needs_image or self.render_mode is not None:
            self._make_renderer(r["appearance"])
        if self.feature_source != "geometry":
            self._make_detector()
        self._clock.reset()
        self.t = 0.0
        self._n_steps = 0
        self._traj_every = max(1, int(round(0.1 / self.dt)))  # top-down trail every 0.1 s
        self.distance = 0.0
        self._omega_cmd_prev = 0.0
        self._damage_prev = damaged = self._dyn.plants_damaged
        self.task.reset(ct0, self.field.row_length, damaged)
        self._trajectory: list[tuple[float, float]] = [pose[:2]]
        self._true, self._meas = INVALID, INVALID
        self._frame(pose)
        _, row_heading, _ = self.field.track(pose)
        heading_error = wrap_angle(pose[2] - row_heading)
        v0, omega0 = wheels_to_unicycle(w0[0], w0[1], self._r, self._d)
        zero_terms = dict.fromkeys(
            self._reward_terms(0.0, ct0, heading_error, omega0, omega0, 0, False), 0.0)
        info = self._info(pose, ct0, heading_error, w0, v0, omega0, damaged, self._s,
                          zero_terms, False, False, w0)
        info["nominal_camera"] = dataclasses.asdict(self.nominal_camera)
        info["true_camera"] = dataclasses.asdict(self.camera)
        info["lag"] = self.lag
        info["episode_seed"] = ep
        return self._obs(), info

    def _draw_start(self, rng: np.random.Generator) -> tuple[float, float, float]:
        """The start pose (``Scenario.start``): jitter, mirroring, and the in-view redraw
        (the extra draws only where ``both_sides`` / ``in_view`` ask for them)."""
        st = self.scenario.start
        assert self.field is not None
        for _ in range(1000):
            pose = (st.x, st.y + rng.uniform(-st.jitter_y, st.jitter_y),
                    st.theta + rng.uniform(-st.jitter_theta, st.jitter_theta))
            if st.both_sides and rng.random() < 0.5:
                pose = (pose[0], -pose[1], -pose[2])
            if not st.in_view:
                return pose
            p, d = self.field.row_line(pose, t_x=self.camera.t_x)
            if self.camera.line_features(np.asarray(pose), p[:2], d[:2]).valid:
                return pose
        raise ValueError(f"scenario {self.scenario.name!r}: no start with the row in view "
                         "in 1000 draws of start (in_view: true)")

    def _make_renderer(self, rng: np.random.Generator) -> None:
        from crowrow_env.vision.render import Appearance, Renderer

        app = Appearance()
        ar = self.scenario.appearance
        if ar.randomize:
            def jit(rgb: tuple[int, int, int], f: float) -> tuple[int, int, int]:
                k = rng.uniform(1 - f, 1 + f, 3)
                return tuple(int(np.clip(c * kk, 0, 255)) for c, kk in zip(rgb, k))

            app = dataclasses.replace(
                app, soil_rgb=jit(app.soil_rgb, ar.soil), plant_rgb=jit(app.plant_rgb, ar.plant),
                brightness=float(rng.uniform(1 - ar.brightness, 1 + ar.brightness)),
                texture_seed=int(rng.integers(1 << 30)))
        W, H = self.image_size
        self._renderer = Renderer(self.field, self.camera.with_resolution(W, H), app,
                                  render_scale=self.render_scale,
                                  backend=self.render_backend)

    def _make_detector(self) -> None:
        from crowrow_env.vision.perception import RowDetector

        W, H = self.image_size
        self._detector = RowDetector(camera=self.nominal_camera.with_resolution(W, H),
                                     plant_height=0.5 * self.scenario.field.plant_height)
        if self.feature_source == "tracked":
            from crowrow_env.vision.tracking import RowTracker

            self._detector = RowTracker(detector=self._detector)

    # ------------------------------------------------------------------ sensing
    def _row_line(self, pose: tuple[float, float, float]) -> tuple[tuple, tuple]:
        assert self.field is not None
        p, d = self.field.row_line(pose, t_x=self.camera.t_x)
        (px, py), (dx, dy) = p.tolist(), d.tolist()
        return (px, py, 0.0), (dx, dy, 0.0)

    def _frame(self, pose: tuple[float, float, float]) -> None:
        """Take a camera frame: true features, the image if needed, measured features."""
        assert self._dyn is not None
        centre, R_cw = self._dyn.camera_pose(self.camera, as_arrays=False)
        p0, d = self._row_line(pose)
        self._true = self.camera.line_features_3d(centre, R_cw, p0, d)
        if self._needs_image:
            self._image = self._renderer.render(centre, R_cw)
        if self.feature_source != "geometry":
            if self.t == 0.0:  # A2: the RoI starts on the row to be followed
                self._detector.seed_track(self._to_image(self._true))
            self._meas = self._perceive(self._image)
        else:
            sc = self.scenario
            self._meas = noisy_features(self._true, self.camera, sc.noise.px, sc.noise.rad,
                                        self._noise_rng, sc.noise.mode)
        # the observation arrays change only at frames: built once here, copied per step
        self._true_obs = self._true.as_observation()
        self._meas_obs = self._meas.as_observation()
        self._primitive = self._meas.primitive if self._meas.valid else self._true.primitive

    def _perceive(self, image: NDArray[np.uint8]) -> LineFeatures:
        """Detected features, converted from image pixels to the 640x480 feature frame."""
        W, H = self.image_size
        det = self._detector
        f = det.track(image) if self.feature_source == "tracked" else det.detect(image)
        return rescale_features(f, self.camera.W / W, self.camera.H / H)

    def _to_image(self, f: LineFeatures) -> LineFeatures:
        """Features in the 640x480 feature frame, converted to image pixels."""
        W, H = self.image_size
        return rescale_features(f, W / self.camera.W, H / self.camera.H)

    def _obs(self) -> Any:
        feats = self._meas_obs.copy()
        if self.obs_type == "features":
            return feats
        if self.obs_type == "rgb":
            return self._image.copy()
        return {"features": feats, "rgb": self._image.copy()}

    # ------------------------------------------------------------------ step
    def _wheel_commands(self, action: Any) -> tuple[float, float, bool]:
        """Wheel-speed commands for ``action`` (clipped to the Box), and whether the
        applied action differs from it: clipped to the Box, or (``unicycle``) a (v, omega)
        whose wheel speeds exceed the wheels' limit, so the robot saturates them. Plain
        floats after one conversion: this runs every step. A non-real action (complex,
        str, object, a string such as ``"0.1"``) raises ValueError."""
        if (type(action) is np.ndarray and action.shape == self._act_shape
                and action.dtype.kind in _REAL_KINDS):
            vals = action.tolist()  # the common case: the action space's own shape
        else:
            a = np.asarray(action) if not isinstance(action, (str, bytes)) else None
            if a is None or a.dtype.kind not in _REAL_KINDS:
                raise ValueError(f"action must be real numbers (an array of shape "
                                 f"{self._act_shape}), got {type(action).__name__} "
                                 f"{action!r:.60}")
            a = a.astype(np.float64)
            vals = a.reshape(-1).tolist()
            if len(vals) != len(self._act_lo) or a.ndim > 1 and a.shape != self._act_shape:
                raise ValueError(f"action must have shape {self._act_shape} for "
                                 f"action_type={self.action_type!r}, got {np.shape(action)}")
        if self._act_omega:
            x = vals[0]
            if not math.isfinite(x):
                raise ValueError(f"action must be finite, got {vals}")
            lo, hi = self._act_lo[0], self._act_hi[0]
            w = lo if x < lo else (hi if x > hi else x)
            wl, wr = unicycle_to_wheels(self.scenario.v_d, w, self._r, self._d)
            return wl, wr, w != x or abs(wl) > self._wmax or abs(wr) > self._wmax
        if not all(map(math.isfinite, vals)):
            raise ValueError(f"action must be finite, got {vals}")
        clipped = [min(max(x, lo), hi) for x, lo, hi in zip(vals, self._act_lo, self._act_hi)]
        if self.action_type == "unicycle":
            wl, wr = unicycle_to_wheels(clipped[0], clipped[1], self._r, self._d)
            wmax = self._wmax
            return wl, wr, clipped != vals or abs(wl) > wmax or abs(wr) > wmax
        wl, wr = clipped[0], clipped[1]
        return wl, wr, clipped != vals

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        # The hot path (~10k calls/s): plain floats and one dict per step, no numpy
        # except the two feature copies (see benchmarks/bench_env.py).
        dyn = self._dyn
        if dyn is None or self.field is None:
            raise RuntimeError("call reset() before step()")
        wl_cmd, wr_cmd, was_clipped = self._wheel_commands(action)
        pose, wheels, tipped = dyn.step(wl_cmd, wr_cmd)
        self._n_steps += 1
        t = self.t = self._n_steps * self.dt  # no drift from summing dt
        wl, wr = wheels
        v, omega = wheels_to_unicycle(wl, wr, self._r, self._d)
        if self.feature_source == "tracked":  # odometry from the wheel speeds
            self._detector.odometry(v, omega, self.dt)
        ct, row_heading, s = self.field.track(pose)
        ds, self._s = s - self._s, s
        self.distance += abs(v) * self.dt
        heading_error = wrap_angle(pose[2] - row_heading)
        if self._clock.due(t):
            self._frame(pose)
        damaged = dyn.plants_damaged
        terminated, truncated = self.task.step(t, ct, s, omega, damaged, self.distance, tipped)
        omega_cmd = (wr_cmd - wl_cmd) * self._r / self._d
        terms = self._reward_terms(ds, ct, heading_error, omega, omega_cmd,
                                   damaged - self._damage_prev, terminated)
        self._omega_cmd_prev, self._damage_prev = omega_cmd, damaged
        if self._n_steps % self._traj_every == 0:
            self._trajectory.append(pose[:2])
        info = self._info(pose, ct, heading_error, wheels, v, omega, damaged, s, terms,
                          was_clipped, tipped, (wl_cmd, wr_cmd))
        if terminated or truncated:
            info["is_success"] = self.task.is_success()
            info["success_metrics"] = self.task.success_metrics()
        obs = self._meas_obs.copy() if self.obs_type == "features" else self._obs()
        return obs, sum(terms.values()), terminated, truncated, info

    def _reward_terms(self, ds: float, ct: float, heading_error: float, omega: float,
                      omega_cmd: float, new_damage: int, failed: bool) -> dict[str, float]:
        """The step's reward terms (:func:`~crowrow_env.rewards.reward_terms`): ``ds`` arc
        length gained (m), ``ct`` cross-track error (m), ``heading_error`` (rad), applied
        ``omega`` and commanded ``omega_cmd`` (rad/s), plants newly damaged, and whether
        the episode failed. The reset ``info`` takes its keys from here, with every term 0."""
        return reward_terms(
            self.weights, h=self.dt, v_d=self.scenario.v_d, ds=ds, ct=ct,
            heading_error=heading_error, omega_norm=omega / self.omega_max,
            d_omega_cmd_norm=(omega_cmd - self._omega_cmd_prev) / self.omega_max,
            new_damage=new_damage, failed=failed)

    def _info(self, pose: tuple[float, float, float], ct: float, heading_error: float,
              wheels: tuple[float, float], v: float, omega: float, damaged: int, s: float,
              terms: dict[str, float], clipped: bool, tipped: bool,
              commands: tuple[float, float]) -> dict[str, Any]:
        """The per-step ``info`` (built here for both reset and step; plain floats)."""
        return {
            "t": self.t, "pose": pose, "cross_track_error": ct, "heading_error": heading_error,
            "features_true": self._true_obs.copy(), "features_measured": self._meas_obs.copy(),
            "primitive": self._primitive, "wheel_speeds": wheels, "v": v, "omega": omega,
            "plants_damaged": damaged, "distance": self.distance, "arc_length": s,
            "reward_terms": terms, "action_clipped": clipped, "tipped_over": tipped,
            "wheel_commands": commands,
        }

    # ------------------------------------------------------------------ render
    def render(self) -> NDArray[np.uint8] | None:
        """The camera view (measured line red, true line cyan, RoI yellow) beside a
        top-down view of the field around the robot and its trajectory."""
        if self.render_mode != "rgb_array" or self._dyn is None or self.field is None:
            return None
        import cv2

        from crowrow_env.vision.perception import draw_overlay
        from crowrow_env.vision.render import top_down

        W, H = self.image_size
        img = self._image if self._needs_image else self._renderer.render(
            *self._dyn.camera_pose(self.camera))
        roi = getattr(getattr(self._detector, "debug", None), "roi", None)
        cam_view = draw_overlay(img, self._to_image(self._meas), self._to_image(self._true),
                                roi=roi)
        cam_view = cv2.resize(cam_view, (480, int(round(480 * H / W))))
        x, y, _ = self._dyn.pose()
        win = (x - 4.0, x + 8.0, y - 3.0, y + 3.0)
        top = top_down(self.field, np.asarray(self._trajectory), 240, 480, window=win,
                       damaged=getattr(self._dyn, "damaged", None))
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
        """Close the renderer and the dynamics; ``keep_physics`` keeps a PyBullet world
        open for the next episode (``reset`` reuses it)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._dyn is not None and not (keep_physics and
                                          isinstance(self._dyn, PyBulletDynamics)):
            self._dyn.close()
            self._dyn = None

    def close(self) -> None:
        self.close_world()
