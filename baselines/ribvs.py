"""The robust IBVS (rIBVS) with a super-twisting-style sliding-mode term (Eqs. 13-19).

    sigma = e + Gamma int e dt
    tau   = K |sigma|^gamma sgn(sigma) + zeta
    nu    = Lambda e + tau                                       (Eqs. 17, 19)
    omega = -J_omega_hat^+ nu                                    (Eq. 13, stabilising sign)

Sign of the integral term. Eq. (13) writes omega = +J^+ nu while the appendix uses
nu = -Lambda sigma - K|sigma|^gamma sgn(sigma) with zeta' = -mu sgn(sigma) (the
super-twisting algorithm). Only the negative overall sign stabilises, and zeta must
then enter with the same sign as the proportional terms: with omega = -J^+ nu as here,
zeta' = +mu sgn(sigma) (the appendix's zeta, which enters with a plus after its
minus-signed nu, is the negative of this one). The tests check that this sign converges
and that the other one does not.

Eq. (13) drops the feed-forward -J^+ J_v v_d and leaves it in the disturbance eta
(Eq. 15). Without it, at 1.5 m/s with actuator lag the switch from the column to the
row primitive overshoots and the row leaves the image (measured in the kinematic
harness, see ``docs/controllers.md``), so ``feedforward=True`` is the default; pass
``feedforward=False`` for Eq. (13) as written.

Gains. K_r = 0.02 I and K_c = 0.2 I are the paper's. gamma = 1/2 is the
super-twisting exponent. The errors are in pixels and radians, and omega is dominated
by the pixel component (|J_omega| is ~200 px per rad/s against ~0.7 rad per rad/s),
so mu and Gamma are set per component: mu_r = (3 px/s^2, 0.01 rad/s^2),
mu_c = (40 px/s^2, 0.05 rad/s^2), Gamma_r = 0.2/s, Gamma_c = 0.5/s. These were chosen
on the kinematic harness (20% miscalibration, lambda = 0.3 s, 2 px / 0.01 rad noise):
mu large enough that zeta cancels the steady bias that a miscalibrated feed-forward
J_v v_d leaves in the column primitive, small enough that the chattering it causes
through the actuator lag stays within a few pixels.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.controller import FeatureController, Memory, _diag
from baselines.switching import Mode


class RIBVS(FeatureController):
    """rIBVS (Eqs. 13, 16-19).

    Args (beyond :class:`~baselines.controller.FeatureController`):
        K_row, K_column: K_r and K_c, the paper's 0.02 I and 0.2 I.
        mu_row, mu_column: the gains of zeta' = mu sgn(sigma) (per component).
        Gamma_row, Gamma_column: the sliding-surface integral gains.
        gamma: the exponent of |sigma|^gamma sgn(sigma), in (0, 1].
        zeta_sign: +1 (stabilising, default) or -1 (the literal Eq. 13 / appendix mix;
            for the sign experiment only).
    """


    def __init__(
        self,
        *args: Any,
        K_row: float | tuple[float, float] = 0.02,
        K_column: float | tuple[float, float] = 0.2,
        mu_row: float | tuple[float, float] = (3.0, 0.01),
        mu_column: float | tuple[float, float] = (40.0, 0.05),
        Gamma_row: float | tuple[float, float] = 0.2,
        Gamma_column: float | tuple[float, float] = 0.5,
        gamma: float = 0.5,
        zeta_sign: float = 1.0,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        if not (0.0 < gamma <= 1.0):
            raise ValueError(f"gamma must lie in (0, 1], got {gamma!r}")
        self.K = {"row": _diag(K_row), "column": _diag(K_column)}
        self.mu = {"row": _diag(mu_row), "column": _diag(mu_column)}
        self.Gamma = {"row": _diag(Gamma_row), "column": _diag(Gamma_column)}
        self.gamma = float(gamma)
        self.zeta_sign = float(zeta_sign)

    def sigma(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> NDArray[np.float64]:
        """The sliding surface sigma = e + Gamma int e (Eqs. 16, 18)."""
        return e + self.Gamma[mode] * mem.int_e

    def law(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> NDArray[np.float64]:
        s = self.sigma(e, mode, mem)
        tau = self.K[mode] * np.abs(s) ** self.gamma * np.sign(s) + mem.zeta
        return self.lambdas[mode] * e + tau

    def integrate(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> None:
        s = self.sigma(e, mode, mem)
        mem.zeta += self.zeta_sign * self.mu[mode] * np.sign(s) * self.dt
        mem.int_e += e * self.dt
