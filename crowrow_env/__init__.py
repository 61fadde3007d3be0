"""crowrow: a benchmark for vision-based row-crop following.

The package is layered; each layer imports only the ones above it in this list
(``tests/test_layering.py`` checks it):

* :mod:`crowrow_env.sim`: the simulated world: the field and its plants (``field``),
  the terrain, the robot (``robot``, its URDF in ``sim/assets``), the PyBullet world
  and its client (``world``, ``bullet``), crop damage, the unicycle kinematics
  (``kinematics``, with ``wrap_angle``) and the plant meshes;
* :mod:`crowrow_env.vision`: the camera model and line features (``camera``, with
  ``camera_pose_from_base``), the renderer and top-down view (``render``,
  ``topdown``), segmentation and line detection (``segmentation``, ``perception``),
  the row tracker (``tracking``), and the feature sources, camera clock and feature
  noise (``sensing``);
* the task, at the package's top: the Gymnasium env (``env``), the junction of its
  parts: the observation and action types (``observations``, ``actions``), the plants
  behind it (``dynamics``), the task interface and the row task (``task``,
  ``row_task``), the reward (``rewards``), the episode draw and seed blocks
  (``episode``), the validated scenarios (``scenario``; the YAML files ship as
  ``crowrow_env/configs``) and the registered ids (``registration``);
* :mod:`crowrow_env.study`: the evaluation of policies: the kinematic harness,
  ``evaluation`` (policy specs, seeds, statistics), ``metrics``, ``trace``, the
  figures, the paper's study (``reproduce``) and the ``crowrow`` command (``cli``).

The policies live outside: ``baselines`` (IBVS, RIBVS, UVC, which take only the camera
model from here) and ``agents`` (learned); the study names them by spec strings
``package.module:Name``, resolved at run time.

Importing the package registers the Gymnasium ids (see :mod:`crowrow_env.registration`),
so ``gymnasium.make("crowrow_env:CropRow-Nominal-Features-v1")`` works in a fresh
(spawned) process.
"""

from crowrow_env.registration import ENV_IDS, register_envs
from crowrow_env.vision.camera import CameraModel, LineFeatures

register_envs()

__all__ = ["CameraModel", "LineFeatures", "ENV_IDS", "register_envs"]
__version__ = "0.1.0"
