"""The common frame of the image-based controllers: primitives, saturation, memory,
on the project's predictor base (:mod:`baselines.predictor`, SB3's ``PolicyPredictor``).

Every controller computes (Eqs. 9, 12, 13)

    v = v_d,    omega = -J_omega^+ (nu + f J_v v_d),

where J_v, J_omega are the image Jacobians of the active primitive evaluated at the
measured features with the NOMINAL camera the controller believes in, e is the
primitive's error (e_x, e_theta) or (e_y, e_theta), f in {0, 1} switches the
feed-forward of the known motion term, and nu is the law of the subclass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from baselines.approach import approach_angle, bound_approach, ground_line
from baselines.jacobians import Rows, image_jacobians
from baselines.predictor import EnvHandle, Predictor, as_handle, split_array
from baselines.switching import Mode, border_point, clamp_to_mode, next_mode
from crowrow_env.vision.camera import CameraModel


@dataclass
class Memory:
    """A controller's state for one env: the primitive, the integrators and the last omega."""

    mode: Mode | None = None
    int_e: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    zeta: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    omega: float = 0.0
    #: the side the row was last seen on (+1 left, -1 right, 0 never seen)
    last_side: float = 0.0
    #: the angle (rad) turned so far while searching for a lost row
    searched: float = 0.0
    #: how long (s) the row has been out of view
    lost_for: float = 0.0
    #: the row primitive's output scale g of the gain supervisor (1: the law's own gain)
    gain: float = 1.0
    #: the supervisor's running mean of omega and of |omega - mean| (rad/s)
    omega_mean: float = 0.0
    omega_dev: float = 0.0
    #: how long (s) the row primitive has been active without a break
    row_time: float = 0.0

    def reset_integrators(self) -> None:
        self.int_e[:] = 0.0
        self.zeta[:] = 0.0


def _diag(value: float | tuple[float, float] | NDArray[np.float64]) -> NDArray[np.float64]:
    arr: NDArray[np.float64] = np.broadcast_to(np.asarray(value, dtype=float), (2,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"gains must be finite and >= 0, got {value!r}")
    return arr


C = TypeVar("C", bound="FeatureController")


class FeatureController(Predictor[Memory]):
    """Base class: a policy from line features (x_v, y_v, theta_v, valid) to ``[omega]``.

    Args:
        camera: the NOMINAL camera model the controller believes in.
        dt: the control period h (s); integrators advance by ``dt`` per call.
        v_d: the desired forward speed (m/s), used in the feed-forward J_v v_d.
        lambda_row, lambda_column: Lambda_r and Lambda_c (diagonals), the paper's
            diag(2.5, 5.0) and diag(0.3, 0.6) by default.
        rows: ``"exact"`` sliding-P Jacobian rows (default) or the paper's ``"classic"``.
        omega_max: |omega| saturation (rad/s).
        enter_px, exit_px: the corner hysteresis of the primitive switch (px), see
            :mod:`baselines.switching`.
        hold_tau: with ``valid = 0`` the last omega decays as exp(-t / hold_tau).
        feedforward: include -J_omega^+ J_v v_d.
        approach_max: a bound (rad) on the approach angle toward the row in the column
            primitive (:mod:`baselines.approach`), or None (the paper's laws, unbounded).
        approach_gain: k_alpha (1/s) of that bound.
        lost_row: what the controller does while ``valid = 0``: ``"decay"`` (the paper's:
            the last omega decays as exp(-t / hold_tau), so the robot ends up driving
            straight) or ``"search"`` (as ``"decay"`` for ``search_delay`` seconds, so a
            dropped frame or two changes nothing; then turn at ``search_rate`` toward the
            side the row was last seen on (:meth:`row_side`) until ``search_angle`` has
            been turned; then let omega decay as in ``"decay"``). When the row is seen
            again after a search, the primitive and the integrators start afresh.
        search_rate: |omega| of the search (rad/s, at most ``omega_max``).
        search_angle: the most the search turns (rad).
        search_delay: how long (s) the row must be out of view before the search.
        gain_adapt: the row-gain supervisor (off in the paper's laws). A camera the
            controller believes wrongly can multiply the row loop's gain (one 20% draw
            triples it), and a long actuator lag shrinks the loop's margin; on the
            PyBullet robot either can hold the row loop in a limit cycle, omega swinging
            +-0.9 rad/s while P stays near the centre. The supervisor watches the applied
            omega: m' = (omega - m) / adapt_tau, d' = (|omega - m| - d) / adapt_tau, a
            running mean m and mean absolute deviation d (rad/s). Once the row
            primitive has been active for ``adapt_delay`` s without a break (so the
            turn onto the row is not taken for an oscillation), it scales the row
            primitive's omega by g: g shrinks as g' = -adapt_rate g while
            d > ``adapt_threshold`` (down to ``adapt_min``), and grows back as
            g' = adapt_recover g while d < adapt_threshold / 2 (up to 1). At the row
            equilibrium omega = 0 whatever g, so the equilibrium is unchanged; g
            lowers the loop gain, and with it the crossover frequency, until the loop
            is stable through the lag.
        adapt_threshold: d (rad/s) above which g shrinks (the env's success rule bounds
            the MAD of omega at 0.2 rad/s; steady following measures 0.01-0.03).
        adapt_rate, adapt_recover: the shrink and recovery rates of g (1/s).
        adapt_min: the least g. adapt_tau: the averaging time constant (s).
        adapt_delay: the row primitive's time (s) before the supervisor acts.

    ``predict`` is :class:`~baselines.predictor.Predictor`'s: one observation of shape
    (4,) or a batch (n, 4), one :class:`Memory` per batch index, fresh where
    ``episode_start`` is true, ``(action, None)`` back. Non-finite features are
    treated as ``valid = 0``; it never raises on an observation of the right shape.
    """

    feedforward_default = True

    def __init__(
        self,
        camera: CameraModel | None = None,
        dt: float = 0.01,
        v_d: float = 1.5,
        lambda_row: float | tuple[float, float] = (2.5, 5.0),
        lambda_column: float | tuple[float, float] = (0.3, 0.6),
        rows: Rows = "exact",
        omega_max: float = 1.0,
        enter_px: float = 4.0,
        exit_px: float = 16.0,
        hold_tau: float = 0.5,
        feedforward: bool | None = None,
        approach_max: float | None = None,
        approach_gain: float = 2.0,
        lost_row: str = "decay",
        search_rate: float = 0.5,
        search_angle: float = 1.2,
        search_delay: float = 0.2,
        gain_adapt: bool = False,
        adapt_threshold: float = 0.1,
        adapt_rate: float = 0.5,
        adapt_recover: float = 0.02,
        adapt_min: float = 0.25,
        adapt_tau: float = 1.0,
        adapt_delay: float = 2.0,
    ) -> None:
        if rows not in ("exact", "classic"):
            raise ValueError(f"rows must be 'exact' or 'classic', got {rows!r}")
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt!r}")
        self.camera = camera if camera is not None else CameraModel()
        self.dt = float(dt)
        self.v_d = float(v_d)
        self.lambdas = {"row": _diag(lambda_row), "column": _diag(lambda_column)}
        self.rows: Rows = rows
        self.omega_max = float(omega_max)
        if not (0.0 <= enter_px <= exit_px):
            raise ValueError(f"need 0 <= enter_px <= exit_px, got {enter_px}, {exit_px}")
        self.enter_px, self.exit_px = float(enter_px), float(exit_px)
        self.hold_tau = float(hold_tau)
        self.hold_decay = math.exp(-dt / hold_tau) if hold_tau > 0 else 0.0
        self.feedforward = self.feedforward_default if feedforward is None else bool(feedforward)
        if approach_max is not None and not (0.0 < approach_max < math.pi / 2):
            raise ValueError(f"approach_max must lie in (0, pi/2) rad or be None, "
                             f"got {approach_max!r}")
        if not (approach_gain > 0 and math.isfinite(approach_gain)):
            raise ValueError(f"approach_gain must be finite and > 0, got {approach_gain!r}")
        self.approach_max = None if approach_max is None else float(approach_max)
        self.approach_gain = float(approach_gain)
        if lost_row not in ("decay", "search"):
            raise ValueError(f"lost_row must be 'decay' or 'search', got {lost_row!r}")
        for name, value in (("search_rate", search_rate), ("search_angle", search_angle)):
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        self.lost_row = lost_row
        self.search_rate, self.search_angle = float(search_rate), float(search_angle)
        if not (search_delay >= 0 and math.isfinite(search_delay)):
            raise ValueError(f"search_delay must be finite and >= 0, got {search_delay!r}")
        self.search_delay = float(search_delay)
        self.gain_adapt = bool(gain_adapt)
        for name, value in (("adapt_threshold", adapt_threshold), ("adapt_rate", adapt_rate),
                            ("adapt_tau", adapt_tau)):
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        for name, value in (("adapt_recover", adapt_recover), ("adapt_delay", adapt_delay)):
            if not (value >= 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if not (0.0 < adapt_min <= 1.0):
            raise ValueError(f"adapt_min must lie in (0, 1], got {adapt_min!r}")
        self.adapt_threshold, self.adapt_rate = float(adapt_threshold), float(adapt_rate)
        self.adapt_recover, self.adapt_min = float(adapt_recover), float(adapt_min)
        self.adapt_tau, self.adapt_delay = float(adapt_tau), float(adapt_delay)
        super().__init__()
        self.last_mode: Mode | None = None
        self._fixed: frozenset[str] = frozenset()  # from_env's overrides, kept on sync

    @classmethod
    def from_env(cls: type[C], env: object, **kwargs: Any) -> C:
        """A controller bound to a crop-row env, for any loop that calls ``predict``.

        ``env`` is the env's fair handle (:class:`~baselines.predictor.EnvHandle`, as
        the study harness passes), or a :class:`~crowrow_env.env.CropRowEnv`, the same
        wrapped (e.g. by ``gymnasium.make``), or a one-env SB3 ``DummyVecEnv`` of one,
        whose handle is taken (:func:`~baselines.predictor.as_handle`): the controller
        keeps only the handle. It reads the NOMINAL camera, the control period (``dt``,
        s) and ``v_d`` (m/s) now, and again on the first ``predict`` call and on every
        call whose ``episode_start`` is true, because each reset draws its own
        miscalibrated nominal camera (:class:`~baselines.predictor.Predictor`'s rule).
        So one controller serves a plain ``reset``/``step`` loop (pass
        ``episode_start=True`` on the first step after each reset) and SB3's
        ``evaluate_policy``, which passes ``episode_start`` after every (automatic)
        reset. ``kwargs`` override any argument of the constructor; an overridden
        camera, dt or v_d is kept fixed.
        """
        handle = as_handle(env)
        settings: dict[str, Any] = {"camera": handle.nominal_camera, "dt": handle.dt,
                                    "v_d": handle.v_d}
        ctrl = cls(**{**settings, **kwargs})
        ctrl._fixed = frozenset(kwargs)
        ctrl.bind(handle)
        return ctrl

    def sync(self, handle: EnvHandle) -> None:
        """Re-read the handle's nominal camera, dt and v_d (those not overridden)."""
        if "camera" not in self._fixed:
            self.camera = handle.nominal_camera
        if "dt" not in self._fixed:
            self.dt = float(handle.dt)
            self.hold_decay = (math.exp(-self.dt / self.hold_tau) if self.hold_tau > 0
                               else 0.0)
        if "v_d" not in self._fixed:
            self.v_d = float(handle.v_d)

    # ------------------------------------------------------------------ protocol
    def split(self, observation: Any) -> tuple[list[Any], bool]:
        """Rows of features (x_v, y_v, theta_v, valid), as float."""
        batch, single = split_array(np.asarray(observation, dtype=float), (4,),
                                    "(x_v, y_v, theta_v, valid)")
        return batch, single

    def new_state(self) -> Memory:
        return Memory()

    def act(self, observation: Any, state: Memory, deterministic: bool) -> NDArray[Any]:
        """``[omega]`` (rad/s) for one env's features."""
        return np.array([self.step(observation, state)], dtype=np.float32)

    # ------------------------------------------------------------------ one step
    def step(self, obs: NDArray[np.float64], mem: Memory) -> float:
        """One control period for one env; updates ``mem`` and returns omega."""
        x_v, y_v, theta_v, valid = (float(v) for v in obs)
        if not (valid >= 0.5 and math.isfinite(x_v) and math.isfinite(y_v)
                and math.isfinite(theta_v)):
            mem.lost_for += self.dt
            if (self.lost_row == "search" and mem.last_side != 0.0
                    and mem.lost_for > self.search_delay + 1e-9
                    and mem.searched < self.search_angle):
                mem.omega = mem.last_side * min(self.search_rate, self.omega_max)
                mem.searched += abs(mem.omega) * self.dt
            else:
                mem.omega *= self.hold_decay
            return mem.omega
        cam = self.camera
        mem.lost_for = 0.0
        if mem.searched > 0.0:  # the row is back after a search: start afresh
            mem.searched, mem.mode = 0.0, None
            mem.reset_integrators()
        if self.lost_row == "search":
            mem.last_side = self.row_side(x_v, y_v, theta_v)
        x_v, y_v = border_point(x_v, y_v, theta_v, cam.W, cam.H)
        mode = next_mode(mem.mode, x_v, y_v, cam.W, cam.H, self.enter_px, self.exit_px)
        if mode != mem.mode:
            mem.reset_integrators()
            mem.mode = mode
        self.last_mode = mode
        x_v, y_v = clamp_to_mode(mode, x_v, y_v, cam.W, cam.H)
        if mode == "row":
            x_v, y_v = self.row_point(x_v, y_v, theta_v)
        if mode == "row":
            e = np.array([x_v - 0.0, theta_v - 0.0])
        else:
            e = np.array([y_v - cam.H / 2.0, theta_v - 0.0])
        J_v, J_w = image_jacobians((x_v, y_v, theta_v), mode, cam, self.rows)
        nu = self.law(e, mode, mem)
        if self.feedforward:
            nu = nu + J_v * self.v_d
        with np.errstate(over="ignore", invalid="ignore"):
            omega = -float(J_w @ nu) / max(float(J_w @ J_w), 1e-12)
            bounded = False
            if mode == "column" and self.approach_max is not None and math.isfinite(omega):
                a = approach_angle(x_v, y_v, theta_v, cam)
                if a is not None:
                    limited = bound_approach(omega, a[0], a[1], self.approach_max,
                                             self.approach_gain)
                    bounded, omega = limited != omega, limited
        if not math.isfinite(omega):  # finite but absurd features (x_v = 1e308) overflow:
            mem.reset_integrators()   # treated as no measurement, never stored
            mem.omega *= self.hold_decay
            return mem.omega
        if self.gain_adapt and mode == "row":
            omega *= mem.gain
        saturated = bounded or abs(omega) > self.omega_max
        omega = min(max(omega, -self.omega_max), self.omega_max)
        if not saturated:  # conditional integration: no wind-up while saturated
            self.integrate(e, mode, mem)
        if self.gain_adapt:
            self.supervise(mode, omega, mem)
        mem.omega = omega
        return omega

    def supervise(self, mode: Mode, omega: float, mem: Memory) -> None:
        """Advance the row-gain supervisor by one period with the applied ``omega``
        (rad/s); see ``gain_adapt`` in the class doc."""
        if mode != "row":
            mem.row_time = 0.0
            return
        mem.row_time += self.dt
        a = min(1.0, self.dt / self.adapt_tau)
        mem.omega_mean += a * (omega - mem.omega_mean)
        mem.omega_dev += a * (abs(omega - mem.omega_mean) - mem.omega_dev)
        if mem.row_time < self.adapt_delay - 1e-9:
            return
        if mem.omega_dev > self.adapt_threshold:
            mem.gain = max(self.adapt_min, mem.gain * math.exp(-self.adapt_rate * self.dt))
        elif mem.omega_dev < 0.5 * self.adapt_threshold:
            mem.gain = min(1.0, mem.gain * math.exp(self.adapt_recover * self.dt))

    def row_point(self, x_v: float, y_v: float, theta_v: float) -> tuple[float, float]:
        """The point of the measured line that the row primitive regulates (px): P on
        the bottom row here; :class:`~baselines.speed.SpeedAwareRIBVS` looks farther."""
        return x_v, y_v

    #: The look-ahead (m) along the row of the point whose side a search turns to.
    search_lookahead = 2.0

    def row_side(self, x_v: float, y_v: float, theta_v: float) -> float:
        """The side of the row (+1 left, -1 right): of the row's point
        ``search_lookahead`` metres on from where it crosses the robot's y axis, on the
        nominal camera's ground line; the image side of P where that fails."""
        g = ground_line(x_v, y_v, theta_v, self.camera)
        if g is not None:
            phi, lateral = g
            side = lateral + self.search_lookahead * math.sin(phi)
            if side != 0.0:
                return 1.0 if side > 0 else -1.0
        return -1.0 if x_v > 0 else 1.0

    def law(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> NDArray[np.float64]:
        """nu for error ``e`` in primitive ``mode`` (subclasses)."""
        raise NotImplementedError

    def integrate(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> None:
        """Advance the subclass's integrators by one period ``dt`` (none by default)."""

