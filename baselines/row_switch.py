"""The analytic row switcher: rIBVS in the rows, a state machine in the headland.

Spec ``baselines:RowSwitcher``, for the whole-field task (``task="field"``,
``obs_type="field_features"``): its observation is (x_v, y_v, theta_v, valid,
odo_distance, odo_heading, row_end), the line features, the wheel odometry of the last
control step (m, rad) and the row-end flag of the env's perception (the plants stop in
the far part of the RoI, with hysteresis; geometric for the ``geometry`` source). It
runs on the geometry, perception and tracked feature sources alike. docs/field.md
documents each state and its gains.

States (``Switch.state``), in order, for every switch:

* ``follow``: :class:`~baselines.field.FieldRIBVS` on the features (its column
  primitive brings P to the bottom row, its row primitive follows). The row-end flag is
  ignored for the first ``ignore_end`` metres of a row (the entry); once it has been
  seen, the loss of the features (the last plants leave the bottom of the image) starts
  the drive out. Features lost for ``lost_end`` metres without the flag also count as
  the row's end (a perception that drops the row's last metres).
* ``drive_out``: straight on by odometry, holding the heading (omega = -k_hold theta,
  theta the odometry heading since the state began), until the axle has driven past the
  row end by the castors' clearance plus ``margin``: ``out_distance`` = the nominal
  camera's nearest ground distance (where the plants left the image) + clearance +
  margin, less what was driven while the features were lost.
* ``turn``: arcs at the bounded yaw rate ``turn_omega`` (R = v_d / turn_omega), each
  ended by the odometry heading: to a row w = |rows apart| x spacing to the side, a
  U-turn (quarter arc, straight w - 2R, quarter arc) when w >= 2R, else an omega turn
  (away by a, toward by pi + 2a, away by a; ``crowrow_env.coverage`` gives a).
* ``approach``: back toward the next row along the planned line (the row w to the
  side, heading reversed), omega = -k_e e - k_psi psi (e the cross-track to the line,
  + left; psi the heading error): by odometry, or, once the camera sees a row where the
  odometry puts the planned one (within ``consistent``), from that row's ground line on
  the nominal camera (:func:`~baselines.approach.ground_line`), until it has been seen
  for ``handover`` frames in a row with |psi| < ``psi_handover``.
* then ``follow`` again with fresh rIBVS memory: the column primitive, then the row
  primitive, enter the row.

The plan (the side and width of each switch) comes from the scenario the controller is
bound to: ``field.n_rows``, ``field.followed``, ``field.row_spacing`` and
``coverage.pattern`` (``from_env``), as a robot knows its field's layout, from the row
the episode starts on (the handle's ``field_plan["start"]``: after an intervention, the
row the robot was put back on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.approach import ground_line, ground_point
from baselines.controller import Memory
from baselines.field import FieldRIBVS
from baselines.predictor import EnvHandle, Predictor, as_handle, split_array
from crowrow_env.vision.camera import CameraModel

#: (side, width) of one switch: side +1 to the left of the travel direction, -1 right.
Plan = list[tuple[float, float]]
#: The odometry's yaw calibration per plant (the env's ``dynamics``): the PyBullet SoyBot
#: turns 1.07-1.13 times what its wheel speeds say in the headland turn (validation
#: seeds 99,001-99,003: its tyres' contact patches lie inside the wheel track); the
#: kinematic model turns exactly as they say.
YAW_SCALE = {"pybullet": 1.1, "kinematic": 1.0}


def serpentine(n_rows: int, pattern: str) -> list[int]:
    """The rows in coverage order, counted from the first (``crowrow_env.coverage``)."""
    if pattern == "skip_one":
        evens = list(range(0, n_rows, 2))
        return evens + [r for r in range(n_rows - 1, -1, -1) if r % 2]
    return list(range(n_rows))


def plan_switches(n_rows: int, pattern: str, spacing: float, followed: str) -> Plan:
    """The (side, width) of each switch: the k-th row is driven along +x for even k."""
    order = serpentine(n_rows, pattern)
    up = 1.0 if followed == "right" else -1.0  # +y per row index
    plan = []
    for k, (a, b) in enumerate(zip(order, order[1:])):
        direction = 1.0 if k % 2 == 0 else -1.0
        plan.append((math.copysign(1.0, (b - a) * up * direction), abs(b - a) * spacing))
    return plan


@dataclass
class Switch:
    """One env's state machine (module docstring)."""

    state: str = "follow"
    ctrl: Memory = field(default_factory=Memory)
    k: int = 0  # switches begun
    row_dist: float = 0.0  # odometry distance since the row was (re)entered
    seen_end: bool = False
    lost_dist: float = 0.0  # distance driven with the features lost
    x: float = 0.0  # odometry pose in the frame where the drive out began
    y: float = 0.0
    th: float = 0.0
    out_distance: float = 0.0
    arc: int = 0
    arc_done: float = 0.0  # heading turned (or distance driven) in the current arc
    valid_frames: int = 0
    last_obs: tuple[float, ...] = ()


class RowSwitcher(Predictor[Switch]):
    """Follow, detect the row end, drive out, turn, approach, enter (module docstring).

    Args:
        camera: the nominal camera; dt: the control period (s); v_d: speed (m/s).
        plan: the (side, width) of each switch (:func:`plan_switches`).
        clearance: how far (m) the axle drives past the row end before turning (the
            castors' distance behind the axle plus their radius: 1.5 m on the SoyBot).
        turn_omega: the yaw rate of the turn (rad/s). omega_max: the rIBVS bound.
        margin: extra drive out (m). ignore_end: the entry length (m) without row-end
            detection. lost_end: metres without features that count as the row end.
        k_hold, k_e, k_psi: the heading-hold and approach gains (rad/s per rad, per m).
        handover, psi_handover: frames in a row that see the planned row, and |psi|
            (rad), for the handover to rIBVS.
        consistent: a row seen in the approach is the planned one when its lateral
            offset (the nominal camera's ground line) is within this (m) of the
            odometry's.
        yaw_scale: the odometry's heading calibration: the heading change is this times
            the wheels' (v_R - v_L) h / d (:data:`YAW_SCALE`; ``from_env`` takes the
            env's plant's).
    """

    def __init__(self, camera: CameraModel | None = None, dt: float = 0.01, v_d: float = 1.5,
                 plan: Plan | None = None, clearance: float = 1.5, turn_omega: float = 1.0,
                 omega_max: float = 1.0, margin: float = 0.3, ignore_end: float = 4.0,
                 lost_end: float = 2.5, k_hold: float = 1.5, k_e: float = 1.0,
                 k_psi: float = 2.0, handover: int = 3, psi_handover: float = 0.2,
                 consistent: float = 0.5, yaw_scale: float = 1.1) -> None:
        for name, value in (("dt", dt), ("v_d", v_d), ("turn_omega", turn_omega),
                            ("omega_max", omega_max)):
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        self.camera = camera or CameraModel()
        self.dt, self.v_d = float(dt), float(v_d)
        self.plan = list(plan or [])
        self.clearance, self.turn_omega = float(clearance), float(turn_omega)
        self.omega_max, self.margin = float(omega_max), float(margin)
        self.ignore_end, self.lost_end = float(ignore_end), float(lost_end)
        self.k_hold, self.k_e, self.k_psi = float(k_hold), float(k_e), float(k_psi)
        self.handover, self.psi_handover = int(handover), float(psi_handover)
        self.consistent, self.yaw_scale = float(consistent), float(yaw_scale)
        self.follower = FieldRIBVS(camera=self.camera, dt=self.dt, v_d=self.v_d,
                                   omega_max=self.omega_max)
        super().__init__()

    @classmethod
    def from_env(cls, env: object, **kwargs: Any) -> RowSwitcher:
        """A switcher bound to a whole-field env (its fair handle,
        :func:`~baselines.predictor.as_handle`): the nominal camera, dt, v_d and the
        handle's ``field_plan`` (the plan, the clearance, the turn rate, the plant's
        odometry calibration), re-read at each episode start (the nominal camera is
        drawn per episode). ``kwargs`` override constructor arguments."""
        handle = as_handle(env)
        ctrl = cls(**{**_settings(handle), **kwargs})
        ctrl.bind(handle)
        return ctrl

    # ------------------------------------------------------------------ protocol
    def sync(self, handle: EnvHandle) -> None:
        """Re-read the handle (:meth:`from_env`)."""
        for k, v in _settings(handle).items():
            setattr(self, k, v)
        self.follower.camera, self.follower.dt = self.camera, self.dt
        self.follower.v_d = self.v_d

    def split(self, observation: Any) -> tuple[list[Any], bool]:
        """Rows of (x_v, y_v, theta_v, valid, odo_distance, odo_heading, row_end)."""
        return split_array(np.asarray(observation, dtype=float), (7,),
                           "(x_v, y_v, theta_v, valid, odo_distance, odo_heading, "
                           "row_end)")

    def new_state(self) -> Switch:
        return Switch()

    def act(self, observation: Any, state: Switch, deterministic: bool) -> NDArray[Any]:
        """``[omega]`` (rad/s) for one env."""
        return np.array([self.step(observation, state)], dtype=np.float32)

    # ------------------------------------------------------------------ one step
    def step(self, obs: NDArray[np.float64], m: Switch) -> float:
        """One control period for one env: the state machine (module docstring)."""
        feats = obs[:4]
        d, dth = float(obs[4]), self.yaw_scale * float(obs[5])
        row_end = float(obs[6]) >= 0.5
        valid = float(obs[3]) >= 0.5 and bool(np.all(np.isfinite(feats)))
        mid = m.th + 0.5 * dth
        m.x += d * math.cos(mid)
        m.y += d * math.sin(mid)
        m.th += dth
        new_frame = tuple(obs[:4].tolist()) != m.last_obs
        m.last_obs = tuple(obs[:4].tolist())
        if m.state == "follow":
            m.row_dist += d
            m.lost_dist = 0.0 if valid else m.lost_dist + d
            if m.row_dist > self.ignore_end and row_end:
                m.seen_end = True
            ended = m.row_dist > self.ignore_end and not valid and (
                m.seen_end or m.lost_dist > self.lost_end)
            if ended and m.k < len(self.plan):
                near = ground_point(0.0, self.camera.H / 2.0, self.camera)
                m.out_distance = max(0.0, (near[0] if near else 0.0) + self.clearance
                                     + self.margin - m.lost_dist)
                m.state, m.x, m.y, m.th = "drive_out", 0.0, 0.0, 0.0
            else:
                return self.follower.step(feats, m.ctrl)
        if m.state == "drive_out":
            if m.x < m.out_distance:
                return self._clip(-self.k_hold * m.th)
            m.state, m.arc, m.arc_done = "turn", 0, 0.0
        side, w = self.plan[m.k]
        if m.state == "turn":
            arcs = self._arcs(side, w)
            while m.arc < len(arcs):
                omega, amount = arcs[m.arc]
                m.arc_done += abs(dth) if omega != 0.0 else d
                if m.arc_done < amount:
                    return omega
                m.arc, m.arc_done = m.arc + 1, 0.0
            m.state, m.valid_frames = "approach", 0
        # approach: along the planned line y = side w, heading pi, by odometry, or by
        # the row's ground line where the camera sees a row where the plan puts it
        e = -(m.y - side * w)  # + when the robot is left of the line (travel -x)
        psi = math.atan2(math.sin(m.th - math.pi), math.cos(m.th - math.pi))
        g = ground_line(float(obs[0]), float(obs[1]), float(obs[2]), self.camera) \
            if valid else None
        seen = g is not None and abs(-g[1] - e) < self.consistent
        if seen:
            assert g is not None
            e, psi = -g[1], -g[0]
        if new_frame:
            m.valid_frames = m.valid_frames + 1 if seen else 0
        if m.valid_frames >= self.handover and abs(psi) < self.psi_handover:
            m.state, m.ctrl, m.k = "follow", Memory(), m.k + 1
            m.row_dist, m.seen_end, m.lost_dist = 0.0, False, 0.0
            return self.follower.step(feats, m.ctrl)
        return self._clip(-self.k_e * e - self.k_psi * psi)

    def _arcs(self, side: float, w: float) -> list[tuple[float, float]]:
        """(omega rad/s, heading to turn rad; or omega 0 and metres) of each arc."""
        R = self.v_d / self.turn_omega
        om = self.turn_omega
        if w >= 2 * R:
            return [(side * om, math.pi / 2), (0.0, w - 2 * R), (side * om, math.pi / 2)]
        x2 = math.sqrt(4 * R * R - (R + w / 2) ** 2)
        a = math.pi / 2 - math.atan2(R + w / 2, x2)
        return [(-side * om, a), (side * om, math.pi + 2 * a), (-side * om, a)]

    def _clip(self, omega: float) -> float:
        return min(max(omega, -self.omega_max), self.omega_max)


def _settings(handle: EnvHandle) -> dict[str, Any]:
    """What a whole-field env's handle fixes: nominal camera, dt, v_d, the plan (from
    the row the episode starts on: an intervention's restart goes on with the switches
    left), the clearance, the turn rate and the odometry's calibration for its plant."""
    plan = getattr(handle, "field_plan", None)
    if plan is None:
        raise ValueError(f"RowSwitcher needs a whole-field scenario (with a coverage "
                         f"block, e.g. 'field'), got {handle.scenario_name!r}")
    return {"camera": handle.nominal_camera, "dt": handle.dt, "v_d": handle.v_d,
            "turn_omega": plan["turn_omega"],
            "plan": plan_switches(plan["n_rows"], plan["pattern"], plan["row_spacing"],
                                  plan["followed"])[:max(0, plan["rows"] - 1)]
                    [int(plan.get("start", 0)):],
            "clearance": plan["clearance"],
            "yaw_scale": YAW_SCALE.get(plan["dynamics"], 1.0)}
