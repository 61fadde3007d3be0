"""Unit vector control (UVC, Shtessel et al. 2014) on the rIBVS sliding surface.

    sigma = e + Gamma int e dt,    nu = Lambda e + K sigma / ||W sigma||,
    omega = -J_omega_hat^+ nu.

sigma mixes pixels and radians; as in the paper its plain norm is used by default, so
the unit vector is dominated by the pixel component, which is also the one that
dominates omega through J_omega^+. ``sigma_scale`` rescales the components first.

Gains. The bound K must exceed the disturbance eta of Eq. (15) (the appendix's
condition K >= ||eta||), which under 20% miscalibration is dominated by the error of
the feed-forward J_v v_d in the column primitive: K_c = (250 px/s, 0.1 rad/s). On the
row, eta is small and K_r = (5 px/s, 0.01 rad/s) keeps the chattering through the
actuator lag small; a boundary layer of 2 (in units of sigma) smooths sgn.
Gamma_r = 0.2/s, Gamma_c = 0.5/s as for rIBVS. Feed-forward on, as for rIBVS.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.controller import FeatureController, Memory, _diag
from baselines.switching import Mode


class UVC(FeatureController):
    """UVC with the same primitives, sliding surface and Jacobians as rIBVS.

    Args (beyond :class:`~baselines.controller.FeatureController`):
        K_row, K_column: the unit-vector gains (per component, px/s and rad/s).
        Gamma_row, Gamma_column: the sliding-surface integral gains.
        sigma_scale: per-component scale (px, rad) in the norm ||sigma / scale||.
        boundary: a boundary layer: sigma/||sigma|| becomes sigma/(||sigma|| + boundary).
    """


    def __init__(
        self,
        *args: Any,
        K_row: float | tuple[float, float] = (5.0, 0.01),
        K_column: float | tuple[float, float] = (250.0, 0.1),
        Gamma_row: float | tuple[float, float] = 0.2,
        Gamma_column: float | tuple[float, float] = 0.5,
        sigma_scale: tuple[float, float] = (1.0, 1.0),
        boundary: float = 2.0,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.K = {"row": _diag(K_row), "column": _diag(K_column)}
        self.Gamma = {"row": _diag(Gamma_row), "column": _diag(Gamma_column)}
        self.sigma_scale = _diag(sigma_scale)
        self.boundary = float(boundary)

    def law(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> NDArray[np.float64]:
        s = e + self.Gamma[mode] * mem.int_e
        n = float(np.linalg.norm(s / self.sigma_scale))
        return self.lambdas[mode] * e + self.K[mode] * (s / self.sigma_scale) / (n + self.boundary)

    def integrate(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> None:
        mem.int_e += e * self.dt
