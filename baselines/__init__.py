"""The paper's analytic controllers as policies: what a controller believes.

``from baselines import IBVS, RIBVS, UVC``. Each implements Stable-Baselines3's
``PolicyPredictor`` protocol on the env's feature observation (x_v, y_v, theta_v, valid).
"""

from baselines.ibvs import IBVS
from baselines.ribvs import RIBVS
from baselines.uvc import UVC

__all__ = ["IBVS", "RIBVS", "UVC"]
