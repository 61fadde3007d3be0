"""crowrow: the row-crop world, its camera, perception, metrics and evaluation harness.

Importing the package registers the Gymnasium ids (see :mod:`crowrow_env.registration`),
so ``gymnasium.make("crowrow_env:CropRow-v0")`` works in a fresh (spawned) process.
"""

from crowrow_env.registration import ENV_IDS, register_envs
from crowrow_env.vision.camera import CameraModel, LineFeatures

register_envs()

__all__ = ["CameraModel", "LineFeatures", "ENV_IDS", "register_envs"]
__version__ = "0.1.0"
