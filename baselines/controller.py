"""The common frame of the image-based controllers: primitives, saturation, memory,
and Stable-Baselines3's ``PolicyPredictor`` protocol.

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

import numpy as np
from numpy.typing import NDArray

from baselines.jacobians import Rows, image_jacobians
from baselines.switching import Mode, clamp_to_mode, next_mode
from crowrow_env.vision.camera import CameraModel


@dataclass
class Memory:
    """A controller's state for one env: the primitive, the integrators and the last omega."""

    mode: Mode | None = None
    int_e: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    zeta: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))
    omega: float = 0.0

    def reset_integrators(self) -> None:
        self.int_e[:] = 0.0
        self.zeta[:] = 0.0


def _diag(value: float | tuple[float, float] | NDArray[np.float64]) -> NDArray[np.float64]:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (2,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"gains must be finite and >= 0, got {value!r}")
    return arr


class FeatureController:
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

    ``predict`` follows SB3's ``PolicyPredictor``: it accepts one observation of shape
    (4,) or a batch (n, 4), keeps one :class:`Memory` per batch index, resets it where
    ``episode_start`` is true, and returns ``(action, None)``. Non-finite features are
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
        self.hold_decay = math.exp(-dt / hold_tau) if hold_tau > 0 else 0.0
        self.feedforward = self.feedforward_default if feedforward is None else bool(feedforward)
        self._memories: list[Memory] = []
        self.last_mode: Mode | None = None

    @classmethod
    def from_env(cls, env: object, **kwargs: object) -> FeatureController:
        """Build for a :class:`~crowrow_env.env.CropRowEnv` (after its reset): with its
        NOMINAL camera, control period and v_d, which ``kwargs`` may override."""
        base = {"camera": env.nominal_camera, "dt": env.dt,  # type: ignore[attr-defined]
                "v_d": env.scenario.v_d}  # type: ignore[attr-defined]
        return cls(**{**base, **kwargs})  # type: ignore[arg-type]

    # ------------------------------------------------------------------ protocol
    def reset(self) -> None:
        """Forget all per-env memory (integrators, primitive, last omega)."""
        self._memories = []

    def predict(
        self,
        observation: NDArray[np.floating],
        state: tuple[NDArray[np.floating], ...] | None = None,
        episode_start: NDArray[np.bool_] | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[np.float32], tuple[NDArray[np.floating], ...] | None]:
        """SB3 ``PolicyPredictor.predict``: features -> ``[omega]`` (rad/s)."""
        obs = np.asarray(observation, dtype=float)
        single = obs.ndim == 1
        batch = obs.reshape(1, -1) if single else obs
        if batch.ndim != 2 or batch.shape[1] != 4:
            raise ValueError(
                f"observation must have shape (4,) or (n, 4) = (x_v, y_v, theta_v, valid), "
                f"got {obs.shape}"
            )
        n = batch.shape[0]
        while len(self._memories) < n:
            self._memories.append(Memory())
        starts = np.zeros(n, bool)
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, bool).reshape(-1), (n,))
        actions = np.zeros((n, 1), dtype=np.float32)
        for i in range(n):
            if starts[i]:
                self._memories[i] = Memory()
            actions[i, 0] = self.step(batch[i], self._memories[i])
        return (actions[0] if single else actions), None

    # ------------------------------------------------------------------ one step
    def step(self, obs: NDArray[np.float64], mem: Memory) -> float:
        """One control period for one env; updates ``mem`` and returns omega."""
        x_v, y_v, theta_v, valid = (float(v) for v in obs)
        if not (valid >= 0.5 and math.isfinite(x_v) and math.isfinite(y_v)
                and math.isfinite(theta_v)):
            mem.omega *= self.hold_decay
            return mem.omega
        cam = self.camera
        mode = next_mode(mem.mode, x_v, y_v, cam.W, cam.H, self.enter_px, self.exit_px)
        if mode != mem.mode:
            mem.reset_integrators()
            mem.mode = mode
        self.last_mode = mode
        x_v, y_v = clamp_to_mode(mode, x_v, y_v, cam.W, cam.H)
        if mode == "row":
            e = np.array([x_v - 0.0, theta_v - 0.0])
        else:
            e = np.array([y_v - cam.H / 2.0, theta_v - 0.0])
        J_v, J_w = image_jacobians((x_v, y_v, theta_v), mode, cam, self.rows)
        nu = self.law(e, mode, mem)
        if self.feedforward:
            nu = nu + J_v * self.v_d
        omega = -float(J_w @ nu) / max(float(J_w @ J_w), 1e-12)
        saturated = abs(omega) > self.omega_max
        omega = min(max(omega, -self.omega_max), self.omega_max)
        if not saturated:  # conditional integration: no wind-up while saturated
            self.integrate(e, mode, mem)
        mem.omega = omega
        return omega

    def law(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> NDArray[np.float64]:
        """nu for error ``e`` in primitive ``mode`` (subclasses)."""
        raise NotImplementedError

    def integrate(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> None:
        """Advance the subclass's integrators by one period ``dt`` (none by default)."""
