"""The predictor of a learned policy: an SB3 checkpoint run on the RAW env.

:class:`LearnedPolicy` loads a checkpoint written by ``crowrow train`` (a ``.zip`` with
its metadata ``.json`` beside it, and the ``VecNormalize`` statistics if the run
normalised observations) with SB3's own ``load`` (``PPO.load``, ``SAC.load``, ...), and
replays everything the agent was trained with on the raw env's observations:

* the config's observation and action wrappers, as the SAME wrapper objects
  (:func:`crowrow_env.wrappers.apply_wrappers`), stacked on a stand-in env that is fed the
  raw observations (scaling, target speed, previous action, frame history);
* ``ActionRepeat``: a new decision every ``repeat`` raw steps, the action held between;
* the ``VecNormalize`` observation statistics, when the run used them;
* the action wrappers' ``action`` maps (``RescaleAction``) back to raw actions (rad/s).

So ``crowrow evaluate agents:PPOFeatures`` runs a learned agent through the same harness,
on the same raw env, as the analytic baselines. It sees only its observation: no nominal
camera, no ground truth.

Safety: an SB3 ``.zip`` holds pickled Python objects (and the ``VecNormalize`` ``.pkl``
is a pickle): loading one runs code from it. Load only checkpoints you trust, such as
the ones shipped in ``agents/checkpoints/`` or your own runs.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from crowrow_env.wrappers import ActionRepeat, apply_wrappers, resolve_wrapper, wrapper_specs

#: The shipped checkpoints.
CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"

_CACHE: dict[tuple[str, float], tuple[Any, dict[str, Any], Any]] = {}


class _Feed(gym.Env):
    """A stand-in for the raw env under the replayed wrappers: ``reset`` and ``step``
    return the raw observation last fed to it; other attributes (``scenario``) come from
    the raw env."""

    def __init__(self, raw: gym.Env) -> None:
        self._raw = raw
        self.observation_space = raw.observation_space
        self.action_space = raw.action_space
        self.obs: Any = None

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._raw, name)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        return self.obs, {}

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        return self.obs, 0.0, False, False, {}


def _split_repeat(wrappers: list[Any], path: Path) -> tuple[int, list[Any]]:
    """The action repeat (1 if none) and the other wrappers; ActionRepeat must be the
    innermost wrapper, directly on the raw env."""
    specs = wrapper_specs(wrappers)
    repeat, rest = 1, list(wrappers)
    for i, (name, kwargs) in enumerate(specs):
        if resolve_wrapper(name) is ActionRepeat:
            if i != 0:
                raise ValueError(f"checkpoint {path}: ActionRepeat must be the first "
                                 f"(innermost) wrapper, it is number {i}")
            repeat = int(kwargs.get("repeat", 3))
            rest = list(wrappers[1:])
    return repeat, rest


def load_checkpoint(path: str | Path) -> tuple[Any, dict[str, Any], Any]:
    """``(model, metadata, vecnormalize or None)`` of a ``crowrow train`` checkpoint,
    loaded once per file version. ValueError naming the path if the checkpoint, its
    metadata or its statistics are missing or unreadable."""
    from agents.config import algo_class

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"checkpoint {p}: no such file")
    meta_path = p.with_suffix(".json")
    if not meta_path.is_file():
        raise ValueError(f"checkpoint {p}: its metadata {meta_path.name} is missing")
    key = (str(p.resolve()), p.stat().st_mtime)
    if key in _CACHE:
        return _CACHE[key]
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        algo = meta["config"]["algo"]
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"checkpoint {p}: unreadable metadata {meta_path.name}: {exc}") from exc
    try:
        model = algo_class(algo).load(str(p), device="cpu")
    except (zipfile.BadZipFile, KeyError, EOFError, RuntimeError, pickle.UnpicklingError,
            OSError, ValueError) as exc:
        raise ValueError(f"checkpoint {p}: not a readable SB3 {algo.upper()} checkpoint "
                         f"({type(exc).__name__}: {exc})") from exc
    vecnorm = None
    if meta.get("vecnormalize"):
        vn_path = p.parent / meta["vecnormalize"]
        try:
            with open(vn_path, "rb") as fh:
                vecnorm = pickle.load(fh)  # noqa: S301 (documented: trusted checkpoints)
        except (OSError, pickle.UnpicklingError, EOFError) as exc:
            raise ValueError(f"checkpoint {p}: unreadable VecNormalize statistics "
                             f"{vn_path}: {exc}") from exc
    _CACHE[key] = (model, meta, vecnorm)
    return _CACHE[key]


def _model_space(space: gym.Space) -> gym.Space:
    """The space SB3 stores in a model trained on ``space``: channels first for a
    channels-last image (SB3's ``VecTransposeImage``), else ``space`` itself."""
    from stable_baselines3.common.preprocessing import (
        is_image_space,
        is_image_space_channels_first,
    )
    from stable_baselines3.common.vec_env import VecTransposeImage

    if isinstance(space, gym.spaces.Box) and is_image_space(space) \
            and not is_image_space_channels_first(space):
        return VecTransposeImage.transpose_space(space)
    return space


class _Replay:
    """The wrapper stack of one env index, fed by raw observations."""

    def __init__(self, raw: gym.Env, wrappers: list[Any]) -> None:
        self.feed = _Feed(raw)
        self.env = apply_wrappers(self.feed, wrappers)
        self.prev_action: NDArray | None = None
        self.steps = 0
        self.raw_action: NDArray | None = None

    def observe(self, raw_obs: Any, start: bool) -> Any:
        """The agent's observation for ``raw_obs`` at a decision (``start``: first)."""
        self.feed.obs = raw_obs
        if start:
            obs, _ = self.env.reset()
        else:
            obs = self.env.step(self.prev_action)[0]
        return obs

    def to_raw(self, action: NDArray) -> NDArray:
        """The raw action of an agent ``action``, through each action wrapper's map."""
        a: Any = action
        env: Any = self.env
        while isinstance(env, gym.Wrapper):
            if isinstance(env, gym.ActionWrapper):
                a = env.action(a)
            env = env.env
        return np.asarray(a, dtype=np.float32)


class LearnedPolicy:
    """An SB3 checkpoint as a ``PolicyPredictor`` on the raw env (module docstring).

    Args:
        checkpoint: the ``.zip`` (its ``.json`` metadata beside it); subclasses name a
            default in :attr:`default_checkpoint`.
        env: the RAW :class:`~crowrow_env.env.CropRowEnv` (for its spaces and v_d).
        deterministic: use the policy's mean action (the default, as in evaluation).

    ``predict(obs, state, episode_start, deterministic)`` takes one raw observation or a
    batch, keeps one replayed wrapper stack per batch index (reset where
    ``episode_start``), and returns raw actions (rad/s) of the env's action shape.
    """

    default_checkpoint: ClassVar[Path | None] = None

    def __init__(self, checkpoint: str | Path, env: gym.Env, deterministic: bool = True) -> None:
        self.path = Path(checkpoint)
        self.model, self.meta, self.vecnorm = load_checkpoint(self.path)
        raw = env.unwrapped
        self.raw = raw
        self.repeat, self.wrappers = _split_repeat(list(self.meta["config"].get("wrappers")
                                                        or []), self.path)
        try:
            probe = _Replay(raw, self.wrappers)
        except ValueError as exc:
            raise ValueError(f"checkpoint {self.path}: its wrappers do not fit this env "
                             f"(observation {raw.observation_space}, action "
                             f"{raw.action_space}): {exc}") from exc
        if _model_space(probe.env.observation_space) != self.model.observation_space:
            raise ValueError(f"checkpoint {self.path}: its observation space "
                             f"{self.model.observation_space} does not match this env's "
                             f"{probe.env.observation_space} (after the checkpoint's wrappers)")
        if probe.env.action_space != self.model.action_space:
            raise ValueError(f"checkpoint {self.path}: its action space "
                             f"{self.model.action_space} does not match this env's "
                             f"{probe.env.action_space} (after the checkpoint's wrappers)")
        self.deterministic = bool(deterministic)
        self._replays: list[_Replay] = []

    @classmethod
    def from_env(cls, env: gym.Env, checkpoint: str | Path | None = None,
                 deterministic: bool = True) -> LearnedPolicy:
        """Build for ``env`` (after its reset) from ``checkpoint`` or the default one."""
        path = checkpoint if checkpoint is not None else cls.default_checkpoint
        if path is None:
            raise ValueError(f"{cls.__name__}: no checkpoint given and no default")
        return cls(path, env, deterministic=deterministic)

    def reset(self) -> None:
        """Forget every env index's history."""
        self._replays = []

    def predict(self, observation: Any, state: Any = None,
                episode_start: NDArray[np.bool_] | None = None,
                deterministic: bool | None = None) -> tuple[NDArray[np.float32], None]:
        """SB3 ``PolicyPredictor.predict`` on RAW observations -> raw actions."""
        det = self.deterministic if deterministic is None else bool(deterministic)
        space = self.raw.observation_space
        obs = observation if isinstance(observation, dict) else np.asarray(observation)
        if isinstance(obs, dict):
            single = np.shape(obs[next(iter(obs))]) == space[next(iter(obs))].shape
            batch = [obs] if single else [{k: v[i] for k, v in obs.items()}
                                          for i in range(len(obs[next(iter(obs))]))]
        else:
            single = obs.shape == space.shape
            if not single and obs.shape[1:] != space.shape:
                raise ValueError(f"observation must have shape {space.shape} or (n, "
                                 f"*{space.shape}), got {obs.shape}")
            batch = [obs] if single else list(obs)
        n = len(batch)
        starts = np.zeros(n, bool)
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, bool).reshape(-1), (n,))
        while len(self._replays) < n:
            self._replays.append(_Replay(self.raw, self.wrappers))
        out = []
        for i, o in enumerate(batch):
            rep = self._replays[i]
            if starts[i]:
                rep.steps = 0
            if rep.steps % self.repeat == 0 or rep.raw_action is None:
                agent_obs = rep.observe(o, rep.steps == 0 or rep.prev_action is None)
                if self.vecnorm is not None and getattr(self.vecnorm, "norm_obs", False):
                    agent_obs = self.vecnorm.normalize_obs(agent_obs)
                action, _ = self.model.predict(agent_obs, deterministic=det)
                rep.prev_action = np.asarray(action)
                rep.raw_action = rep.to_raw(rep.prev_action).reshape(self.raw.action_space.shape)
            rep.steps += 1
            out.append(rep.raw_action)
        actions = np.stack(out).astype(np.float32)
        return (actions[0] if single else actions), None
