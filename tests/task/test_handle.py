"""The fair handle (``crowrow_env.handle.PolicyHandle``): what ``from_env`` may read, live
per episode, and no path from it to the true camera, the field, the pose or the env."""

from __future__ import annotations

import gc
import pickle
import types
import weakref
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest

import crowrow_env  # noqa: F401  (registers the ids)
from agents import PPOFeatures
from agents.pipeline import PerceptionRIBVS
from baselines import RIBVS
from baselines.predictor import HANDLE_MEMBERS, EnvHandle, as_handle
from crowrow_env.handle import PolicyHandle
from crowrow_env.sim.field import Field
from crowrow_env.study.evaluation import run_episode
from crowrow_env.study.specs import make_policy
from crowrow_env.vision.camera import CameraModel

#: miscalibrate "camera": the TRUE camera is the drawn one, the nominal the paper's
KIN = {"scenario": "paper", "dynamics": "kinematic", "feature_source": "geometry",
       "scenario_overrides": {"duration": 0.5, "miscalibrate": "camera"}}


@pytest.fixture
def env() -> Any:
    e = gym.make("crowrow_env:CropRow-Paper-Features-v1", **KIN)
    e.reset(seed=5)
    yield e
    e.close()


def _opaque(obj: object) -> bool:
    """C and Cython functions and methods (their referents are their module's globals
    or their object, walked already) and modules' globals."""
    if isinstance(obj, types.FunctionType):
        return False  # a Python function: its closure is walked
    name = type(obj).__name__
    if "function" in name or "method" in name or name in ("ModuleSpec", "getset_descriptor"):
        return True
    return isinstance(obj, dict) and "__spec__" in obj and "__name__" in obj


def reachable(root: object, stop: tuple[object, ...] = (), limit: int = 50_000) -> list[object]:
    """Every object reachable from ``root`` by references (``gc.get_referents``, closures
    and weak references followed) and by attribute access (``dir``/``getattr``,
    properties included), not entering classes, modules or functions' globals (from
    which the whole interpreter is reachable). Objects in ``stop`` are listed, not
    walked through. The walk must end below ``limit``."""
    seen: dict[int, object] = {}
    todo = [root]
    while todo:
        obj = todo.pop()
        if id(obj) in seen or isinstance(obj, (type, types.ModuleType)) or _opaque(obj):
            continue
        seen[id(obj)] = obj
        assert len(seen) < limit, "the walk did not end"
        if any(obj is o for o in stop):
            continue
        if isinstance(obj, types.FunctionType):
            todo.extend(c.cell_contents for c in (obj.__closure__ or ()))
            continue
        if isinstance(obj, (str, bytes, int, float, complex, bool, types.CodeType)):
            continue
        if isinstance(obj, weakref.ref):
            todo.append(obj())
        todo.extend(gc.get_referents(obj))
        if isinstance(obj, (tuple, list, dict, set, frozenset)) \
                or type(obj).__module__.startswith("numpy"):
            continue  # their properties make new objects (a.T.T...): referents suffice
        for name in dir(obj):
            if name.startswith("__") and name.endswith("__"):
                continue
            try:
                value = getattr(obj, name)
            except Exception:  # noqa: BLE001 - a property may refuse
                continue
            todo.append(value.__func__ if isinstance(value, types.MethodType) else value)
    return list(seen.values())


def test_the_handle_conforms_to_the_protocol_and_reads_the_env(env: Any) -> None:
    raw = env.unwrapped
    h = raw.policy_handle()
    assert isinstance(h, PolicyHandle) and isinstance(h, EnvHandle)
    assert all(hasattr(h, m) for m in HANDLE_MEMBERS)
    assert h.nominal_camera == raw.nominal_camera and h.nominal_camera is not raw.nominal_camera
    assert (h.dt, h.v_d) == (raw.dt, raw.scenario.v_d)
    assert h.scenario_name == "paper" and h.plant_height == raw.scenario.field.plant_height
    assert h.observation_space == raw.observation_space
    assert h.observation_space is not raw.observation_space
    assert h.action_space == raw.action_space and h.image_size == raw.image_size
    assert as_handle(env) is not None and as_handle(h) is h
    with pytest.raises(ValueError, match=r"needs a crowrow env; CartPoleEnv has no \['nominal_c"):
        PolicyHandle.of(gym.make("CartPole-v1"))


def test_the_nominal_camera_is_live_per_episode() -> None:
    e = gym.make("crowrow_env:CropRow-Paper-Features-v1", **{**KIN, "scenario_overrides": {
        "duration": 0.5, "miscalibrate": "belief"}})  # the belief drawn per episode
    h = PolicyHandle.of(e)
    e.reset(seed=1)
    first = h.nominal_camera
    assert first == e.unwrapped.nominal_camera
    e.reset(seed=2)
    assert h.nominal_camera == e.unwrapped.nominal_camera != first
    e.close()


def test_the_handle_is_read_only_and_has_no_dict(env: Any) -> None:
    h = env.unwrapped.policy_handle()
    with pytest.raises(TypeError):
        vars(h)
    assert not hasattr(h, "__dict__")
    with pytest.raises(AttributeError):
        h.dt = 1.0  # type: ignore[misc]  # the property has no setter: read-only
    with pytest.raises(AttributeError, match="read-only"):
        h._dt = 1.0
    with pytest.raises(AttributeError, match="read-only"):
        h.env = env.unwrapped


def test_pickling_gives_a_detached_snapshot(env: Any) -> None:
    raw = env.unwrapped
    h = raw.policy_handle()
    fn, args = h.__reduce__()
    assert all(a is not raw and not hasattr(a, "scenario") for a in args)
    for dumps in (pickle.dumps, cloudpickle.dumps):
        blob = dumps(h)
        assert b"CropRowEnv" not in blob and b"Field" not in blob
        copy = pickle.loads(blob)
        assert isinstance(copy, PolicyHandle) and copy.nominal_camera == h.nominal_camera
        assert (copy.dt, copy.v_d, copy.image_size) == (h.dt, h.v_d, h.image_size)


class Spy:
    """A policy that keeps what from_env gave it, and drives straight."""

    given: Any = None

    def __init__(self, handle: Any) -> None:
        self.handle = handle

    @classmethod
    def from_env(cls, handle: Any) -> Spy:
        Spy.given = handle
        return cls(handle)

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[Any, None]:
        return np.zeros(1, np.float32), None


def _assert_no_truth(root: object, raw: Any) -> None:
    truth_cam, pose = raw.camera, np.asarray(raw.plant.pose(), float)
    assert truth_cam != raw.nominal_camera  # the test can tell the two cameras apart
    for obj in reachable(root, stop=(raw,)):
        assert obj is not raw, "the env is reachable"
        assert not isinstance(obj, Field), "the field is reachable"
        assert not (isinstance(obj, CameraModel) and obj == truth_cam), "the true camera"
        assert obj is not raw.plant and obj is not raw.field
        if isinstance(obj, (np.ndarray, tuple)) and np.shape(obj) == pose.shape:
            try:
                same = np.array_equal(np.asarray(obj, float), pose)
            except (TypeError, ValueError):
                same = False
            assert not same, "the pose is reachable"


class Slotted:
    __slots__ = ("_env",)

    def __init__(self, env: object) -> None:
        self._env = weakref.ref(env)


def test_the_walk_finds_an_env_behind_a_closure_a_slot_or_a_weakref(env: Any) -> None:
    raw = env.unwrapped
    for holder in (lambda: raw.nominal_camera, Slotted(raw), types.SimpleNamespace(e=raw)):
        assert any(obj is raw for obj in reachable(holder, stop=(raw,)))


def test_a_policy_cannot_reach_the_truth_through_its_handle(env: Any) -> None:
    """The harness gives ``from_env`` the handle, not the env; nothing reachable from the
    handle (by attribute or by reference) is the env, the true camera, the field or the
    pose."""
    raw = env.unwrapped
    run_episode(env, Spy, seed=5)
    given = Spy.given
    assert isinstance(given, PolicyHandle) and given is not raw
    env.reset(seed=5)
    _assert_no_truth(make_policy(Spy, env).handle, raw)
    _assert_no_truth(given, raw)


def test_the_policies_built_from_an_env_keep_only_its_handle(env: Any) -> None:
    """The README's ``RIBVS.from_env(env)`` with a Gymnasium env still works and keeps
    no path to the truth; so do the learned agent and the pipeline from a handle."""
    raw = env.unwrapped
    ctrl = RIBVS.from_env(env)
    assert isinstance(ctrl.handle, PolicyHandle) and ctrl.camera == raw.nominal_camera
    _assert_no_truth(ctrl, raw)
    learned = PPOFeatures.from_env(raw.policy_handle())
    action, _ = learned.predict(env.reset(seed=5)[0], None, np.array([True]), True)
    assert action.shape == (1,)
    rgb = gym.make("crowrow_env:CropRow-Paper-Features-v1", **{**KIN, "obs_type": "rgb",
                                                "image_size": (96, 72)})
    obs, _ = rgb.reset(seed=5)
    pipe = PerceptionRIBVS.from_env(rgb.unwrapped.policy_handle())
    assert pipe.image_size == (96, 72) and pipe.camera == rgb.unwrapped.nominal_camera
    assert pipe.predict(obs, None, np.array([True]), True)[0].shape == (1,)
    rgb.close()
