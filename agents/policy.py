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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from baselines.predictor import EnvHandle, Predictor, as_handle, split_array
from crowrow_env.wrappers import ActionRepeat, apply_wrappers, resolve_wrapper, wrapper_specs

#: The shipped checkpoints.
CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"

_CACHE: dict[tuple[str, float], tuple[Any, dict[str, Any], Any]] = {}


@dataclass(frozen=True)
class _ScenarioView:
    """The scenario as the replayed wrappers may read it (``TargetSpeed`` reads v_d)."""

    name: str
    v_d: float


class _Feed(gym.Env[Any, Any]):
    """A stand-in for the raw env under the replayed wrappers, built from the policy's
    fair handle: ``reset`` and ``step`` return the raw observation last fed to it; it
    has the handle's spaces, ``dt`` and a ``scenario`` of its name and v_d only."""

    def __init__(self, handle: EnvHandle) -> None:
        self.observation_space = handle.observation_space
        self.action_space = handle.action_space
        self.dt = handle.dt
        self.scenario = _ScenarioView(handle.scenario_name, handle.v_d)
        self.obs: Any = None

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


def _mode(policy: Any, obs: Any) -> Any:
    """The deterministic action tensor SB3's ``policy._predict(obs, True)`` returns, by
    the same modules and ops but without building the action distribution: the Gaussian
    mean of an actor-critic policy (PPO, A2C: ``get_distribution(obs).mode()`` is that
    mean), the tanh of the squashed Gaussian's mean of an actor (SAC, TD3's kin, TQC;
    gSDE alike: its mode is its bijector's tanh of the mean). Other policies go through
    ``_predict`` itself."""
    import torch as th
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution,
        SquashedDiagGaussianDistribution,
        StateDependentNoiseDistribution,
    )
    from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy

    if isinstance(policy, ActorCriticPolicy) \
            and type(policy.action_dist) is DiagGaussianDistribution:
        features = BasePolicy.extract_features(policy, obs, policy.pi_features_extractor)
        return policy.action_net(policy.mlp_extractor.forward_actor(features))
    actor: Any = getattr(policy, "actor", None)
    dist = getattr(actor, "action_dist", None)
    if type(dist) is SquashedDiagGaussianDistribution or (
            type(dist) is StateDependentNoiseDistribution and dist.bijector is not None):
        mean, _, _ = actor.get_action_dist_params(obs)
        return th.tanh(mean)
    return policy._predict(obs, deterministic=True)


def greedy_action(policy: Any, observation: Any) -> NDArray[Any]:
    """SB3's ``policy.predict(observation, deterministic=True)[0]``, step for step
    (``obs_to_tensor``, the deterministic action under ``no_grad``, the Box action
    unscaled or clipped), less two costs of one observation per decision: the switch of
    every module to eval mode on each call (:class:`LearnedPolicy` does it once) and the
    action distribution built around the mode (:func:`_mode`). Less than half the
    call's CPU time; ``tests/agents/test_policy.py`` checks that the actions are SB3's,
    bit for bit, for every shipped algorithm."""
    import torch as th

    obs, vectorized = policy.obs_to_tensor(observation)
    with th.no_grad():
        actions = _mode(policy, obs)
    space = policy.action_space
    out: NDArray[Any] = np.asarray(actions.cpu().numpy()).reshape((-1, *space.shape))
    if isinstance(space, gym.spaces.Box):
        out = np.asarray(policy.unscale_action(out) if policy.squash_output
                         else np.clip(out, space.low, space.high))
    return out if vectorized else out.squeeze(axis=0)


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
        algo_cls: Any = algo_class(algo)  # an SB3 algorithm class (PPO, SAC, ...)
        model = algo_cls.load(str(p), device="cpu")
    except Exception as exc:  # noqa: BLE001 - SB3 reports a truncated file by assert
        # (zipfile.BadZipFile, AssertionError "No data found", EOFError, RuntimeError ...)
        raise ValueError(f"checkpoint {p}: not a readable SB3 {algo.upper()} checkpoint "
                         f"({type(exc).__name__}: {exc})") from exc
    vecnorm = None
    vn_path = _statistics_path(p, meta_path, meta.get("vecnormalize"))
    if vn_path is not None:
        try:
            with open(vn_path, "rb") as fh:
                vecnorm = _attached(pickle.load(fh))  # noqa: S301 (documented: trusted)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError,
                TypeError, IndexError, ImportError) as exc:
            raise ValueError(f"checkpoint {p}: unreadable VecNormalize statistics "
                             f"{vn_path}: {type(exc).__name__}: {exc}") from exc
    _CACHE[key] = (model, meta, vecnorm)
    return _CACHE[key]


def _statistics_path(path: Path, meta_path: Path, name: object) -> Path | None:
    """The VecNormalize statistics file the metadata names (None: not normalised): a
    file name inside the checkpoint's folder; ValueError naming the path otherwise."""
    if name is None or name is False or name == "":
        return None
    if not isinstance(name, str):
        raise ValueError(f"checkpoint {path}: metadata {meta_path.name}: vecnormalize must "
                         f"be a file name beside the checkpoint, got {name!r}")
    folder = path.parent.resolve()
    target = (path.parent / name).resolve()
    if not target.is_relative_to(folder):
        raise ValueError(f"checkpoint {path}: metadata {meta_path.name}: its vecnormalize "
                         f"file {target} lies outside the checkpoint's folder {folder}")
    if not target.is_file():
        raise ValueError(f"checkpoint {path}: its VecNormalize statistics {target} are "
                         f"missing")
    return target


class _Spaces(gym.Env[Any, Any]):
    """An env of given spaces only, for the venv a VecNormalize needs attached."""

    def __init__(self, observation_space: gym.Space[Any], action_space: gym.Space[Any]):
        self.observation_space, self.action_space = observation_space, action_space


def _attached(vecnorm: Any) -> Any:
    """``vecnorm`` (a VecNormalize as unpickled, with no venv) with a venv of its own
    spaces attached, as SB3's ``VecNormalize.load`` does: a VecNormalize pickles only
    with one (its ``__getstate__`` drops the venv and the attributes it set)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    if not isinstance(vecnorm, VecNormalize):
        raise ValueError(f"not a VecNormalize but a {type(vecnorm).__name__}")
    if vecnorm.venv is None:
        obs, act = vecnorm.observation_space, vecnorm.action_space
        vecnorm.set_venv(DummyVecEnv([lambda: _Spaces(obs, act)]))
    return vecnorm


def _model_space(space: gym.Space[Any]) -> gym.Space[Any]:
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

    def __init__(self, handle: EnvHandle, wrappers: list[Any]) -> None:
        self.feed = _Feed(handle)
        self.env = apply_wrappers(self.feed, wrappers)
        self.prev_action: NDArray[Any] | None = None
        self.steps = 0
        self.raw_action: NDArray[Any] | None = None

    def observe(self, raw_obs: Any, start: bool) -> Any:
        """The agent's observation for ``raw_obs`` at a decision (``start``: first)."""
        self.feed.obs = raw_obs
        if start:
            obs, _ = self.env.reset()
        else:
            obs = self.env.step(self.prev_action)[0]
        return obs

    def to_raw(self, action: NDArray[Any]) -> NDArray[np.float32]:
        """The raw action of an agent ``action``, through each action wrapper's map."""
        a: Any = action
        env: Any = self.env
        while isinstance(env, gym.Wrapper):
            if isinstance(env, gym.ActionWrapper):
                a = env.action(a)
            env = env.env
        return np.asarray(a, dtype=np.float32)


class LearnedPolicy(Predictor[_Replay]):
    """An SB3 checkpoint as a ``PolicyPredictor`` on the raw env (module docstring).

    Args:
        checkpoint: the ``.zip`` (its ``.json`` metadata beside it); subclasses name a
            default in :attr:`default_checkpoint`.
        env: the env's fair handle (:class:`~baselines.predictor.EnvHandle`: its
            spaces, dt, v_d and scenario name are all the replayed wrappers read), or a
            :class:`~crowrow_env.env.CropRowEnv`, whose handle is taken.
        deterministic: use the policy's mean action (the default, as in evaluation).

    ``predict(obs, state, episode_start, deterministic)`` is
    :class:`~baselines.predictor.Predictor`'s: one raw observation or a batch, one
    replayed wrapper stack per batch index (fresh where ``episode_start``), raw actions
    (rad/s) of the env's action shape back. A policy pickles with ``cloudpickle`` (as
    Ray and ``SubprocVecEnv`` ship it; the replayed Gymnasium wrappers hold local
    functions, which plain ``pickle`` refuses) with its model, statistics, handle and
    per-env state.
    """

    default_checkpoint: ClassVar[Path | None] = None

    def __init__(self, checkpoint: str | Path, env: object, deterministic: bool = True) -> None:
        super().__init__()
        self.path = Path(checkpoint)
        self.model, self.meta, self.vecnorm = load_checkpoint(self.path)
        handle = as_handle(env)
        self.observation_space = handle.observation_space
        self.action_space = handle.action_space
        self._handle_for_replay = handle
        self.repeat, self.wrappers = _split_repeat(list(self.meta["config"].get("wrappers")
                                                        or []), self.path)
        try:
            probe = _Replay(handle, self.wrappers)
        except ValueError as exc:
            raise ValueError(f"checkpoint {self.path}: its wrappers do not fit this env "
                             f"(observation {self.observation_space}, action "
                             f"{self.action_space}): {exc}") from exc
        if _model_space(probe.env.observation_space) != self.model.observation_space:
            raise ValueError(f"checkpoint {self.path}: its observation space "
                             f"{self.model.observation_space} does not match this env's "
                             f"{probe.env.observation_space} (after the checkpoint's wrappers)")
        if probe.env.action_space != self.model.action_space:
            raise ValueError(f"checkpoint {self.path}: its action space "
                             f"{self.model.action_space} does not match this env's "
                             f"{probe.env.action_space} (after the checkpoint's wrappers)")
        self.deterministic = bool(deterministic)
        self.model.policy.set_training_mode(False)  # what SB3's predict sets on each call

    @classmethod
    def from_env(cls, env: object, checkpoint: str | Path | None = None,
                 deterministic: bool = True) -> LearnedPolicy:
        """Build for ``env`` (its fair handle, or an env whose handle is taken) from
        ``checkpoint`` or the default one."""
        path = checkpoint if checkpoint is not None else cls.default_checkpoint
        if path is None:
            raise ValueError(f"{cls.__name__}: no checkpoint given and no default")
        return cls(path, env, deterministic=deterministic)

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Unpickled: re-attach the statistics' venv, so the policy pickles again."""
        self.__dict__.update(state)
        if self.vecnorm is not None:
            self.vecnorm = _attached(self.vecnorm)

    def predict(
        self,
        observation: Any,
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool | None = None,
    ) -> tuple[NDArray[Any], None]:
        """The base's ``predict``; ``deterministic=None`` uses the policy's own."""
        det = self.deterministic if deterministic is None else bool(deterministic)
        return super().predict(observation, state, episode_start, det)

    # ------------------------------------------------------------------ one env
    def split(self, observation: Any) -> tuple[list[Any], bool]:
        """One raw observation (an array, or a dict of arrays) or a batch of them."""
        space = self.observation_space
        if isinstance(observation, dict) and isinstance(space, gym.spaces.Dict):
            key = next(iter(observation))
            single = np.shape(observation[key]) == space[key].shape
            if single:
                return [observation], True
            return [{k: v[i] for k, v in observation.items()}
                    for i in range(len(observation[key]))], False
        shape = space.shape
        assert shape is not None
        return split_array(observation, tuple(shape), "the env's observation")

    def new_state(self) -> _Replay:
        return _Replay(self._handle_for_replay, self.wrappers)

    def act(self, observation: Any, state: _Replay, deterministic: bool) -> NDArray[Any]:
        """The raw action: a new decision every ``repeat`` raw steps, held between."""
        det, rep = bool(deterministic), state
        if rep.steps % self.repeat == 0 or rep.raw_action is None:
            agent_obs = rep.observe(observation, rep.steps == 0 or rep.prev_action is None)
            if self.vecnorm is not None and getattr(self.vecnorm, "norm_obs", False):
                agent_obs = self.vecnorm.normalize_obs(agent_obs)
            action = greedy_action(self.model.policy, agent_obs) if det \
                else self.model.predict(agent_obs, deterministic=False)[0]
            rep.prev_action = np.asarray(action)
            rep.raw_action = rep.to_raw(rep.prev_action).reshape(self.action_space.shape)
        rep.steps += 1
        return rep.raw_action
