"""The classic IBVS with Cherubini's column and row primitives (Eqs. 9 and 12).

    omega = -J_omega^+ (Lambda e + J_v v_d),    v = v_d.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from baselines.controller import FeatureController, Memory
from baselines.switching import Mode


class IBVS(FeatureController):
    """Classic IBVS (Eqs. 9, 12): nu = Lambda e, with the feed-forward J_v v_d.

    Built as ``IBVS(camera=CameraModel(), dt=0.01, v_d=1.5, **gains)``; see
    :class:`~baselines.controller.FeatureController` for the arguments.
    """


    def law(self, e: NDArray[np.float64], mode: Mode, mem: Memory) -> NDArray[np.float64]:
        return self.lambdas[mode] * e
