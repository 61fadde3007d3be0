"""One predictor base for every policy: SB3's ``PolicyPredictor`` with one rule for
batching and ``episode_start``, and the ``Protocol`` of what ``from_env`` may read.

:class:`Predictor` is the base of the analytic controllers
(:class:`~baselines.controller.FeatureController`), the learned policies
(:class:`agents.policy.LearnedPolicy`) and the pixels pipeline
(:class:`agents.pipeline.PerceptionRIBVS`). A subclass says how to split an observation
into one observation per env (:meth:`Predictor.split`), what one env's state is
(:meth:`Predictor.new_state`), how to act for one env (:meth:`Predictor.act`) and what
to re-read from its handle at an episode start (:meth:`Predictor.sync`). ``predict``
applies the rule:

1. ``observation`` is one env's observation (the action comes back without a batch
   axis) or a batch of n (actions of shape (n, *action_shape));
2. ``episode_start`` is None (no env starts), one flag for all, or one flag per
   observation; any other size is a ValueError;
3. each batch index keeps its own state: a fresh one the first time the index is
   seen, and a fresh one wherever ``episode_start`` is true;
4. a predictor bound to an env by ``from_env`` serves that one env: it takes one
   observation per call (ValueError otherwise), and re-reads its handle
   (:meth:`Predictor.sync`: the episode's nominal camera, ...) on the first call after
   binding or :meth:`Predictor.reset` and on every call whose ``episode_start`` is
   true, because each reset draws its own nominal camera;
5. it returns ``(actions, None)`` (no recurrent state).

Why here: ``baselines`` is the lowest layer holding a policy (it may import only
``crowrow_env.vision.camera`` of crowrow_env), and ``agents`` imports both ``baselines``
and crowrow_env, so the base all three kinds share lives in ``baselines``, with the
:class:`EnvHandle` protocol beside it. The task layer's concrete handle,
:class:`crowrow_env.handle.PolicyHandle`, conforms to the protocol structurally (a
Protocol needs no import, so the layers stay one-way); ``tests/task/test_handle.py`` checks it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Generic, Protocol, TypeVar, runtime_checkable

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from crowrow_env.vision.camera import CameraModel

if TYPE_CHECKING:  # SB3 imports torch (1.6 s): only the type checker needs the protocol
    from stable_baselines3.common.type_aliases import PolicyPredictor


@runtime_checkable
class EnvHandle(Protocol):
    """What a policy's ``from_env`` may read of an env: the fair handle (all read-only;
    :class:`crowrow_env.handle.PolicyHandle` is the env's)."""

    @property
    def nominal_camera(self) -> CameraModel:
        """The current episode's nominal camera (what the operator believes)."""

    @property
    def dt(self) -> float:
        """The control period h (s)."""

    @property
    def v_d(self) -> float:
        """The desired forward speed (m/s)."""

    @property
    def observation_space(self) -> spaces.Space[Any]:
        """The env's observation space."""

    @property
    def action_space(self) -> spaces.Space[Any]:
        """The env's action space."""

    @property
    def scenario_name(self) -> str:
        """The scenario's name."""

    @property
    def plant_height(self) -> float:
        """The crops' nominal height (m)."""

    @property
    def image_size(self) -> tuple[int, int]:
        """(W, H) of the env's images (px)."""


#: The members of :class:`EnvHandle`, for error messages.
HANDLE_MEMBERS = ("nominal_camera", "dt", "v_d", "observation_space", "action_space",
                  "scenario_name", "plant_height", "image_size")


def as_handle(env: object) -> EnvHandle:
    """The handle of what ``from_env`` was given: a handle itself; a crowrow env (its
    ``policy_handle()``), the same inside Gymnasium wrappers (``unwrapped``), or a
    one-env SB3 vectorised env of one. ValueError naming what is missing otherwise."""
    envs = getattr(env, "envs", None)
    if envs is not None and not isinstance(env, EnvHandle):
        if len(envs) != 1:
            raise ValueError(f"from_env needs one env, got a vectorised env of {len(envs)}; "
                             f"build one policy per env")
        env = envs[0]
    inner = getattr(env, "unwrapped", env)
    make = getattr(inner, "policy_handle", None)
    if callable(make):
        handle = make()
        if isinstance(handle, EnvHandle):
            return handle
    if isinstance(env, EnvHandle):
        return env
    missing = [m for m in HANDLE_MEMBERS if not hasattr(inner, m)]
    raise ValueError(f"from_env needs a crowrow env or its policy handle (with "
                     f"{', '.join(HANDLE_MEMBERS)}); {type(inner).__name__} has no "
                     f"policy_handle() and no {missing}")


def episode_starts(episode_start: object, n: int) -> NDArray[np.bool_]:
    """One start flag per observation of a batch of ``n`` (rule 2 of the module doc)."""
    if episode_start is None:
        return np.zeros(n, bool)
    flags = np.asarray(episode_start, bool).reshape(-1)
    if flags.size not in (1, n):
        raise ValueError(f"episode_start must hold one flag per observation ({n}), "
                         f"or one for all; got {flags.size}")
    return np.broadcast_to(flags, (n,))


def split_array(observation: object, shape: tuple[int, ...],
                what: str) -> tuple[list[NDArray[Any]], bool]:
    """``observation`` as one array of ``shape`` (single) or a batch ``(n, *shape)``:
    the per-env arrays and whether it was single. ValueError naming ``what``."""
    obs = np.asarray(observation)
    if obs.shape == shape:
        return [obs], True
    if obs.ndim == len(shape) + 1 and obs.shape[1:] == shape:
        return list(obs), False
    raise ValueError(f"observation must have shape {shape} or (n, *{shape}) = {what}, "
                     f"got {obs.shape}")


S = TypeVar("S")


class Predictor(Generic[S]):
    """The base of every policy's ``predict`` (module docstring); ``S`` is one env's
    state. Subclasses implement :meth:`split`, :meth:`new_state` and :meth:`act`, and
    :meth:`sync` if they read their handle per episode; bind with :meth:`bind`."""

    def __init__(self) -> None:
        self._states: list[S] = []
        self._handle: EnvHandle | None = None
        self._synced = True

    # ------------------------------------------------------------------ subclasses
    def split(self, observation: Any) -> tuple[list[Any], bool]:
        """One observation per env, and whether ``observation`` was a single one."""
        raise NotImplementedError

    def new_state(self) -> S:
        """A fresh state for one env (a new episode)."""
        raise NotImplementedError

    def act(self, observation: Any, state: S, deterministic: bool) -> NDArray[Any]:
        """One env's action for its ``observation``; updates ``state``."""
        raise NotImplementedError

    def sync(self, handle: EnvHandle) -> None:
        """Re-read what changes per episode from ``handle`` (nothing by default)."""

    # ------------------------------------------------------------------ the rule
    @property
    def handle(self) -> EnvHandle | None:
        """The handle this predictor is bound to (None: not bound)."""
        return self._handle

    def bind(self, handle: EnvHandle) -> None:
        """Serve the one env behind ``handle``, re-read on the next ``predict``."""
        self._handle = handle
        self._synced = False

    def reset(self) -> None:
        """Forget every env's state; a bound predictor re-reads its handle next call."""
        self._states = []
        self._synced = self._handle is None

    def state(self, i: int = 0) -> S:
        """Batch index ``i``'s state (created fresh if the index is new)."""
        while len(self._states) <= i:
            self._states.append(self.new_state())
        return self._states[i]

    def predict(
        self,
        observation: Any,
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[Any], None]:
        """SB3 ``PolicyPredictor.predict`` by the rule of the module docstring."""
        batch, single = self.split(observation)
        n = len(batch)
        starts = episode_starts(episode_start, n)
        if self._handle is not None:
            if n != 1:
                raise ValueError(f"a policy bound to one env by from_env takes one "
                                 f"observation per call, got a batch of {n}")
            if bool(starts.any()) or not self._synced:
                self.sync(self._handle)
                self._synced = True
        out = []
        for i, obs in enumerate(batch):
            if i < len(self._states) and starts[i]:
                self._states[i] = self.new_state()
            out.append(np.asarray(self.act(obs, self.state(i), deterministic)))
        actions = np.stack(out).astype(np.float32)
        return (actions[0] if single else actions), None


if TYPE_CHECKING:
    def _is_policy_predictor(p: Predictor[Any]) -> PolicyPredictor:
        return p  # mypy checks that the base satisfies SB3's protocol
