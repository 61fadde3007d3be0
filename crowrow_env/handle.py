"""The fair handle: what a policy's ``from_env`` may read of a crop-row env.

A policy is built from a :class:`PolicyHandle`, not from the env: the study harness
(:func:`crowrow_env.study.specs.make_policy`) builds one per env and passes it to
``from_env`` (or to a factory), and ``from_env(env)`` given a Gymnasium env derives it
itself through :meth:`CropRowEnv.policy_handle <crowrow_env.env.CropRowEnv.policy_handle>`.
It gives, as read-only properties:

* ``nominal_camera``: the CURRENT episode's nominal camera (what the operator believes
  the mounting and intrinsics to be), read live, so a policy that re-reads it on
  ``episode_start`` follows each reset's draw;
* ``dt``: the control period h (s); ``v_d``: the desired forward speed (m/s);
* ``observation_space``, ``action_space``: the env's spaces;
* ``scenario_name``; ``plant_height``: the crops' nominal height (m);
* ``image_size``: (W, H) of the env's images (px);
* ``field_plan``: for a whole-field scenario (:mod:`crowrow_env.coverage`), what the
  robot knows of the field it covers: ``n_rows``, ``rows`` (K), ``pattern``,
  ``row_spacing`` (m), ``followed``, ``turn_omega`` (rad/s), ``clearance`` (m the axle
  drives past a row's end before the castors clear it), ``dynamics`` (the plant,
  whose odometry calibration a robot knows) and ``start`` (the position, in the
  coverage order, of the row the episode starts on: 0 from the scenario's start, the
  row an intervention put the robot back on, as the person who did it would say; read
  live, like the nominal camera); None for a row scenario.

It gives no path to the true camera, the field, the pose or the env: the handle has
``__slots__`` (no ``__dict__``), holds only copies of the static values, and reaches
the env through no attribute. The live camera is looked up in this module's private
table of weak references, keyed by the handle; every property returns a copy.
Pickling a handle gives a snapshot of the current values, detached from the env. (Python
has no sandbox, so a policy could still search the interpreter's objects for the env;
the handle makes the fair inputs the only ones a policy is given, and
``tests/task/test_handle.py`` checks that nothing else is reachable from it.)

The handle conforms to :class:`baselines.predictor.EnvHandle`, the ``Protocol`` the
policies are typed against (a Protocol is structural: the task layer does not import
``baselines``).
"""

from __future__ import annotations

import copy
import dataclasses
import weakref
from typing import Any, Protocol

from gymnasium import spaces

from crowrow_env.vision.camera import CameraModel


class _Source(Protocol):
    """What a handle reads live from its env: the current nominal camera."""

    @property
    def nominal_camera(self) -> CameraModel: ...


#: handle -> a weak reference to its env (the one live link; not reachable from a handle)
_SOURCES: weakref.WeakKeyDictionary[PolicyHandle, weakref.ReferenceType[_Source]] = (
    weakref.WeakKeyDictionary())


def _start_row(env: Any) -> int:
    """The coverage-order place of the row the env's current episode starts on (0
    before any reset, and for a task without one)."""
    return int(getattr(getattr(env, "task", None), "start_k", 0))


class PolicyHandle:
    """A read-only view of one crop-row env for a policy (module docstring).

    Args:
        nominal_camera: the nominal camera, used when ``source`` is None (a snapshot).
        dt, v_d, observation_space, action_space, scenario_name, plant_height,
        image_size: the env's settings (copied).
        source: the env whose CURRENT nominal camera the handle reads (weakly held,
            outside the handle); None for a fixed snapshot.
        field_plan: the whole field's plan (module docstring), or None.
    """

    __slots__ = ("_camera", "_dt", "_v_d", "_observation_space", "_action_space",
                 "_scenario_name", "_plant_height", "_field_plan", "_image_size",
                 "__weakref__")

    def __init__(self, nominal_camera: CameraModel, dt: float, v_d: float,
                 observation_space: spaces.Space[Any], action_space: spaces.Space[Any],
                 scenario_name: str, plant_height: float, image_size: tuple[int, int],
                 source: _Source | None = None,
                 field_plan: dict[str, Any] | None = None) -> None:
        if not isinstance(nominal_camera, CameraModel):
            raise ValueError(f"nominal_camera must be a CameraModel, got "
                             f"{type(nominal_camera).__name__}")
        self._camera = dataclasses.replace(nominal_camera)
        self._dt = float(dt)
        self._v_d = float(v_d)
        self._observation_space = copy.deepcopy(observation_space)
        self._action_space = copy.deepcopy(action_space)
        self._scenario_name = str(scenario_name)
        self._plant_height = float(plant_height)
        self._field_plan = None if field_plan is None else dict(field_plan)
        W, H = (int(v) for v in image_size)
        self._image_size = (W, H)
        if source is not None:
            _SOURCES[self] = weakref.ref(source)

    @classmethod
    def of(cls, env: Any) -> PolicyHandle:
        """The live handle of a :class:`~crowrow_env.env.CropRowEnv` (or of the env
        inside Gymnasium wrappers: its ``unwrapped``)."""
        raw = getattr(env, "unwrapped", env)
        missing = [a for a in ("nominal_camera", "dt", "scenario", "observation_space",
                               "action_space", "image_size") if not hasattr(raw, a)]
        if missing:
            raise ValueError(f"a policy handle needs a crowrow env; {type(raw).__name__} "
                             f"has no {missing}")
        sc = raw.scenario
        plan = None
        if getattr(sc, "coverage", None) is not None:
            fc, cov, spec = sc.field, sc.coverage, raw.robot_spec
            plan = {"n_rows": fc.n_rows, "rows": fc.n_rows if cov.rows is None else cov.rows,
                    "pattern": cov.pattern, "row_spacing": fc.row_spacing,
                    "followed": fc.followed, "turn_omega": cov.turn_omega,
                    "clearance": abs(spec.castor_x) + spec.castor_radius,
                    "dynamics": raw.dynamics, "start": _start_row(raw)}
        return cls(raw.nominal_camera, raw.dt, sc.v_d, raw.observation_space,
                   raw.action_space, sc.name, sc.field.plant_height, raw.image_size,
                   source=raw, field_plan=plan)

    # ------------------------------------------------------------------ the view
    @property
    def nominal_camera(self) -> CameraModel:
        """The current episode's nominal camera (a copy)."""
        ref = _SOURCES.get(self)
        env = ref() if ref is not None else None
        if env is not None:
            object.__setattr__(self, "_camera", dataclasses.replace(env.nominal_camera))
        return dataclasses.replace(self._camera)

    @property
    def dt(self) -> float:
        """The control period h (s)."""
        return self._dt

    @property
    def v_d(self) -> float:
        """The desired forward speed (m/s)."""
        return self._v_d

    @property
    def observation_space(self) -> spaces.Space[Any]:
        """The env's observation space (a copy)."""
        return copy.deepcopy(self._observation_space)

    @property
    def action_space(self) -> spaces.Space[Any]:
        """The env's action space (a copy)."""
        return copy.deepcopy(self._action_space)

    @property
    def scenario_name(self) -> str:
        """The scenario's name."""
        return self._scenario_name

    @property
    def plant_height(self) -> float:
        """The crops' nominal height (m)."""
        return self._plant_height

    @property
    def image_size(self) -> tuple[int, int]:
        """(W, H) of the env's images (px)."""
        return self._image_size

    @property
    def field_plan(self) -> dict[str, Any] | None:
        """The whole field's plan (a copy; module docstring), or None; its ``start`` is
        the current episode's, read live like the nominal camera."""
        if self._field_plan is None:
            return None
        ref = _SOURCES.get(self)
        env = ref() if ref is not None else None
        if env is not None:
            object.__setattr__(self, "_field_plan",
                               {**self._field_plan, "start": _start_row(env)})
        return dict(self._field_plan)

    # ------------------------------------------------------------------ protocol
    def __setattr__(self, name: str, value: object) -> None:
        if hasattr(self, "_image_size"):  # set once, in __init__
            raise AttributeError(f"a PolicyHandle is read-only (tried to set {name!r})")
        object.__setattr__(self, name, value)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        """A snapshot of the current values, detached from the env."""
        return (PolicyHandle, (self.nominal_camera, self._dt, self._v_d,
                               self._observation_space, self._action_space,
                               self._scenario_name, self._plant_height, self._image_size,
                               None, self._field_plan))

    def __repr__(self) -> str:
        W, H = self._image_size
        return (f"PolicyHandle(scenario={self._scenario_name!r}, dt={self._dt}, "
                f"v_d={self._v_d}, image_size=({W}, {H}))")
