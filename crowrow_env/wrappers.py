"""Gymnasium wrappers that turn :class:`~crowrow_env.env.CropRowEnv` into a well-scaled
learning problem, and the small pure transforms they apply.

The raw env speaks the controllers' units: features (x_v, y_v, theta_v, valid) in pixels
of the 640x480 feature frame and radians, actions in rad/s, one step per 0.01 s. For a
learner, stack (innermost first):

1. :class:`ActionRepeat` (``repeat=3``): one decision holds its action for 3 control
   steps (33 Hz, the camera's rate); the rewards are summed.
2. :class:`UnitAction`: gymnasium's ``RescaleAction`` to [-1, 1] (float32 bounds).
3. :class:`ScaledFeatures`: the features scaled to about [-1, 1] by
   :class:`FeatureScaler`, an invalid frame mapped to :data:`INVALID_SENTINEL`.
4. :class:`TargetSpeed` (optional): v_d / 3 m/s appended, for agents trained on several
   speeds.
5. :class:`PreviousAction`: the previous action (in the agent's units) appended.
6. gymnasium's ``FrameStackObservation(stack_size=n)``: a short history.

:func:`~crowrow_env.wrapper_stack.apply_wrappers` (re-exported here) builds such a stack
from a list of ``{"module:Class": kwargs}`` mappings (the YAML form of
``configs/agents/*.yaml``), so a learned policy's predictor (:mod:`agents.policy`) replays
the very same wrapper objects on the raw env's observations: nothing of the transforms is
written twice.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import RescaleAction
from numpy.typing import NDArray

from crowrow_env.wrapper_stack import (
    WRAPPER_MODULES,
    apply_wrappers,
    resolve_wrapper,
    wrapper_specs,
)

#: The scaled features of an invalid frame (no line in view): P two half-heights above
#: the image centre, where no valid P lies, and the flag at -1 (valid frames have +1), so
#: a network never mistakes "no line" for the on-row features (0, 1, 0, +1).
INVALID_SENTINEL = np.array([0.0, -2.0, 0.0, -1.0], dtype=np.float32)

__all__ = ["INVALID_SENTINEL", "WRAPPER_MODULES", "ActionRepeat", "FeatureGlitches",
           "FeatureScaler", "MirrorEpisodes", "PreviousAction", "ResetSeeds", "ScaledFeatures",
           "TargetSpeed", "UnitAction", "append_values", "apply_wrappers", "resolve_wrapper",
           "wrapper_specs"]


@dataclass(frozen=True)
class FeatureScaler:
    """The pure map from raw line features to scaled ones (float32, shape (4,)).

    For a valid frame (valid >= 0.5, all finite):
    ``(x_v / (W/2), (y_v - H/2) / (H/2), theta_v / (pi/2), +1)``, each of the first
    three clipped to [-clip, clip]: P on the bottom border has y = +1, on a side column
    x = +-1; theta_v in (-pi, pi] maps into (-2, 2]. Otherwise :data:`INVALID_SENTINEL`.

    Args:
        width, height: the feature frame in pixels (the env's 640x480).
        clip: the bound of the scaled coordinates (dimensionless, > 2).
    """

    width: float = 640.0
    height: float = 480.0
    clip: float = 4.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"FeatureScaler.{name} must be finite and > 0 (px), got {v!r}")
        if not (math.isfinite(self.clip) and self.clip > 2.0):
            raise ValueError(f"FeatureScaler.clip must be finite and > 2, got {self.clip!r}")

    @property
    def space(self) -> spaces.Box:
        """The Box of the scaled features."""
        c = float(self.clip)
        return spaces.Box(np.array([-c, -c, -c, -1.0], np.float32),
                          np.array([c, c, c, 1.0], np.float32))

    def __call__(self, features: NDArray[np.floating]) -> NDArray[np.float32]:
        f = np.asarray(features, dtype=np.float64).reshape(-1)
        if f.shape != (4,):
            raise ValueError(f"features must have shape (4,) = (x_v, y_v, theta_v, valid), "
                             f"got {np.shape(features)}")
        if not (f[3] >= 0.5 and np.all(np.isfinite(f[:3]))):
            return INVALID_SENTINEL.copy()
        hw, hh = 0.5 * self.width, 0.5 * self.height
        out = np.array([f[0] / hw, (f[1] - hh) / hh, f[2] / (0.5 * math.pi)])
        out = np.clip(out, -self.clip, self.clip)
        return np.append(out, 1.0).astype(np.float32)


def _box_1d(space: gym.Space, who: str) -> spaces.Box:
    if not (isinstance(space, spaces.Box) and len(space.shape) == 1):
        raise ValueError(f"{who} needs a 1-D Box observation (obs_type='features'), "
                         f"got {space}")
    return space


class ScaledFeatures(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Observations scaled by :class:`FeatureScaler` (``width``, ``height``, ``clip``)."""

    def __init__(self, env: gym.Env, width: float = 640.0, height: float = 480.0,
                 clip: float = 4.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, width=width, height=height, clip=clip)
        super().__init__(env)
        box = _box_1d(env.observation_space, "ScaledFeatures")
        if box.shape != (4,):
            raise ValueError(f"ScaledFeatures needs the raw (4,) features, got {box.shape}")
        self.scaler = FeatureScaler(float(width), float(height), float(clip))
        self.observation_space = self.scaler.space

    def observation(self, observation: NDArray[np.floating]) -> NDArray[np.float32]:
        return self.scaler(observation)


def append_values(obs: NDArray[np.floating], values: Sequence[float] | NDArray) -> NDArray:
    """``obs`` with ``values`` appended, as float32 (the pure part of the wrappers below)."""
    return np.concatenate([np.asarray(obs, np.float32).reshape(-1),
                           np.asarray(values, np.float32).reshape(-1)])


def _extended(box: spaces.Box, low: NDArray, high: NDArray) -> spaces.Box:
    return spaces.Box(np.concatenate([box.low, low]).astype(np.float32),
                      np.concatenate([box.high, high]).astype(np.float32))


class PreviousAction(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The previous action appended to a 1-D observation (zeros at reset).

    The action is recorded in this wrapper's own units (the agent's, e.g. [-1, 1] when
    it sits above ``RescaleAction``) and clipped to the action space, as the env clips.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        box = _box_1d(env.observation_space, "PreviousAction")
        act = env.action_space
        if not isinstance(act, spaces.Box):
            raise ValueError(f"PreviousAction needs a Box action space, got {act}")
        self._low = act.low.reshape(-1).astype(np.float32)
        self._high = act.high.reshape(-1).astype(np.float32)
        self.observation_space = _extended(box, self._low, self._high)
        self._prev = np.zeros_like(self._low)

    def reset(self, **kwargs: Any) -> tuple[NDArray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._prev = np.zeros_like(self._low)
        return append_values(obs, self._prev), info

    def step(self, action: Any) -> tuple[NDArray, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        a = np.asarray(action, np.float32).reshape(-1)
        self._prev = np.clip(a, self._low, self._high)
        return append_values(obs, self._prev), reward, terminated, truncated, info


class TargetSpeed(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The scenario's desired speed v_d / ``scale`` (m/s over m/s) appended to a 1-D
    observation: an agent trained on several speeds knows which one it drives at, as
    the analytic laws do (they take v_d from the env)."""

    def __init__(self, env: gym.Env, scale: float = 3.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, scale=scale)
        super().__init__(env)
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"TargetSpeed.scale must be finite and > 0 (m/s), got {scale!r}")
        box = _box_1d(env.observation_space, "TargetSpeed")
        self.scale = float(scale)
        self.observation_space = _extended(box, np.zeros(1), np.full(1, 2.0))

    def observation(self, observation: NDArray[np.floating]) -> NDArray[np.float32]:
        v_d = float(self.env.unwrapped.scenario.v_d)  # type: ignore[attr-defined]  # a crowrow env
        return append_values(observation, [min(v_d / self.scale, 2.0)])


class ActionRepeat(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Each action held for ``repeat`` control steps; the rewards are summed.

    ``repeat=3`` at the 100 Hz control rate is one decision per camera frame (33 Hz).
    The episode may end inside a repeat; the last step's observation and info are
    returned, with ``info["repeat_steps"]`` the control steps actually taken.
    """

    def __init__(self, env: gym.Env, repeat: int = 3) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, repeat=repeat)
        super().__init__(env)
        if isinstance(repeat, bool) or not isinstance(repeat, (int, np.integer)) or repeat < 1:
            raise ValueError(f"ActionRepeat.repeat must be an integer >= 1, got {repeat!r}")
        self.repeat = int(repeat)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        total, n = 0.0, 0
        while n < self.repeat:
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            n += 1
            if terminated or truncated:
                break
        info["repeat_steps"] = n
        return obs, total, terminated, truncated, info


class UnitAction(RescaleAction):
    """gymnasium's ``RescaleAction`` to [``low``, ``high``] (default [-1, 1]), with the
    bounds as float32 arrays, so the new Box keeps the env's dtype without a precision
    warning."""

    def __init__(self, env: gym.Env, low: float = -1.0, high: float = 1.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, low=low, high=high)
        shape = env.action_space.shape
        super().__init__(env, np.full(shape, low, np.float32), np.full(shape, high, np.float32))


class ResetSeeds(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Reset seeds from a fixed list, so that training and validation fields are chosen,
    and disjoint, whatever the caller (SB3 resets without seeds).

    Args:
        seeds: the reset seeds (before the env's ``split`` maps them into its range).
        order: ``"cycle"`` (in order, from the start again after :meth:`restart`; for
            validation) or ``"random"`` (uniform draws from ``seeds`` by a generator
            seeded with ``rng_seed``; for training).

    Every reset uses a seed from ``seeds``: an explicit ``reset(seed=s)`` re-seeds the
    random draw with ``s`` (``"random"``) or restarts the cycle (``"cycle"``), so SB3's
    ``VecEnv.seed`` keeps a run reproducible without ever leaving the list.
    ``last_seed`` is the reset seed of the current episode.
    """

    def __init__(self, env: gym.Env, seeds: Iterable[int], order: str = "random",
                 rng_seed: int = 0) -> None:
        self.seeds = np.asarray(list(seeds), dtype=np.int64)
        gym.utils.RecordConstructorArgs.__init__(self, seeds=self.seeds.tolist(), order=order,
                                                 rng_seed=rng_seed)
        super().__init__(env)
        if self.seeds.size == 0:
            raise ValueError("ResetSeeds.seeds must not be empty")
        if order not in ("cycle", "random"):
            raise ValueError(f"ResetSeeds.order must be 'cycle' or 'random', got {order!r}")
        self.order = order
        self._rng = np.random.default_rng(rng_seed)
        self._next = 0
        self.last_seed: int | None = None

    def restart(self) -> None:
        """Start the cycle from its first seed again."""
        self._next = 0

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if self.order == "cycle":
            if seed is not None:
                self._next = 0
            seed = int(self.seeds[self._next % self.seeds.size])
            self._next += 1
        else:
            if seed is not None:
                self._rng = np.random.default_rng(int(seed))
            seed = int(self._rng.choice(self.seeds))
        self.last_seed = int(seed)
        return self.env.reset(seed=int(seed), options=options)


class MirrorEpisodes(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Training-time mirror symmetry on the RAW rgb env: each episode is mirrored with
    probability ``p``, its images flipped left-right and its ω commands negated. A
    mirrored episode is the mirror field (y -> -y, θ -> -θ) seen through the same
    camera: the differential-drive plant and the reward are symmetric, so an agent
    trained on both halves meets every start from both sides equally often. The draw
    comes from its own generator, re-seeded from each explicit reset seed (the env's
    draws are untouched). For training configs' ``train_wrappers`` only: the predictor
    never replays it."""

    def __init__(self, env: gym.Env, p: float = 0.5) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, p=p)
        super().__init__(env)
        space = env.observation_space
        if not (isinstance(space, gym.spaces.Box) and len(space.shape) == 3):
            raise ValueError(f"MirrorEpisodes needs rgb (H, W, 3) observations, got {space}")
        act = env.action_space
        if not (isinstance(act, gym.spaces.Box) and act.shape == (1,)
                and np.allclose(act.low, -act.high)):
            raise ValueError(f"MirrorEpisodes needs a symmetric (1,) omega action, got {act}")
        if not 0.0 <= float(p) <= 1.0:
            raise ValueError(f"MirrorEpisodes.p must lie in [0, 1], got {p!r}")
        self.p = float(p)
        self._rng = np.random.default_rng(0)
        self.mirrored = False

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        if kwargs.get("seed") is not None:
            self._rng = np.random.default_rng([int(kwargs["seed"]), 0x3144])
        self.mirrored = bool(self._rng.random() < self.p)
        return self._obs(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        a = -np.asarray(action, dtype=np.float32) if self.mirrored else action
        obs, reward, terminated, truncated, info = self.env.step(a)
        return self._obs(obs), reward, terminated, truncated, info

    def _obs(self, obs: NDArray) -> NDArray:
        return np.ascontiguousarray(obs[:, ::-1]) if self.mirrored else obs


class FeatureGlitches(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Training-time sensor faults on the RAW features (px, rad), like a detector that
    briefly locks onto a wrong line or loses the row: from each control step a glitch
    starts with probability ``p_start``, lasts a geometric number of steps (mean
    ``mean_steps``), and for its length either reports no line (probability
    ``p_invalid``) or offsets the features by a constant drawn at its start (x_v, y_v by
    U(-px, px), theta_v by U(-rad, rad)). Its generator is re-seeded from each explicit
    reset seed (not from the env's, whose draws it leaves untouched). For training
    configs' ``train_wrappers`` only: the predictor never replays it (it models the
    sensor, not the agent).
    """

    def __init__(self, env: gym.Env, p_start: float = 0.003, mean_steps: float = 15.0,
                 px: float = 150.0, rad: float = 0.3, p_invalid: float = 0.3) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, p_start=p_start, mean_steps=mean_steps,
                                                 px=px, rad=rad, p_invalid=p_invalid)
        super().__init__(env)
        box = _box_1d(env.observation_space, "FeatureGlitches")
        if box.shape != (4,):
            raise ValueError(f"FeatureGlitches needs the raw (4,) features, got {box.shape}")
        for name, v, hi in (("p_start", p_start, 1.0), ("p_invalid", p_invalid, 1.0)):
            if not (0.0 <= v <= hi):
                raise ValueError(f"FeatureGlitches.{name} must lie in [0, 1], got {v!r}")
        if not (mean_steps >= 1.0 and px >= 0.0 and rad >= 0.0):
            raise ValueError(f"FeatureGlitches: need mean_steps >= 1, px >= 0, rad >= 0, got "
                             f"{mean_steps!r}, {px!r}, {rad!r}")
        self.p_start, self.p_end = float(p_start), 1.0 / float(mean_steps)
        self.px, self.rad, self.p_invalid = float(px), float(rad), float(p_invalid)
        self._rng = np.random.default_rng(0)
        self._left = 0
        self._offset: NDArray | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        if kwargs.get("seed") is not None:  # its own stream: the env's draws are untouched
            self._rng = np.random.default_rng([int(kwargs["seed"]), 0x6C17C4])
        self._left = 0
        return obs, info

    def observation(self, observation: NDArray[np.floating]) -> NDArray[np.float32]:
        rng = self._rng
        if self._left == 0 and rng.random() < self.p_start:
            self._left = int(rng.geometric(self.p_end))
            if rng.random() < self.p_invalid:
                self._offset = None
            else:
                self._offset = np.array([rng.uniform(-self.px, self.px),
                                         rng.uniform(-self.px, self.px),
                                         rng.uniform(-self.rad, self.rad), 0.0])
        if self._left == 0:
            return observation
        self._left -= 1
        if self._offset is None:
            return np.zeros(4, np.float32)
        if observation[3] < 0.5:
            return observation
        return (np.asarray(observation, np.float64) + self._offset).astype(np.float32)
