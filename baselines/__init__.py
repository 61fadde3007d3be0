"""The paper's analytic controllers as policies: what a controller believes.

``from baselines import IBVS, RIBVS, UVC``: the paper's laws (Eqs. 9-19). Each
implements Stable-Baselines3's ``PolicyPredictor`` protocol on the env's feature
observation (x_v, y_v, theta_v, valid). ``FieldRIBVS`` and ``FieldUVC`` turn on the
approach bound and the lost-row search; ``SpeedAwareRIBVS`` adds a speed-scheduled
look-ahead to the row primitive (see ``docs/baselines.md``). ``RowSwitcher`` covers a
whole field (``task="field"``): rIBVS in the rows, a state machine in the headland
(``docs/field.md``).

``RIBVS.from_env(env)`` (``env`` the env's fair handle, as the study harness passes it,
or an env from ``gymnasium.make``, its unwrapped env, or a one-env ``DummyVecEnv``,
whose handle is taken) gives a controller bound to that env's handle: it re-reads the
nominal camera, control period and v_d on the first ``predict`` and whenever
``episode_start`` is true, so each episode uses its own (miscalibrated) nominal camera,
in a plain loop and in SB3's ``evaluate_policy`` alike (the rule of
:mod:`baselines.predictor`)::

    env = gymnasium.make("crowrow_env:CropRow-Paper-Features-v1")
    policy = RIBVS.from_env(env)
    obs, info = env.reset(seed=0)
    start = True
    while True:
        action, _ = policy.predict(obs, episode_start=start, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        start = terminated or truncated
        if start:
            break
"""

from baselines.field import FieldRIBVS, FieldUVC
from baselines.ibvs import IBVS
from baselines.ribvs import RIBVS
from baselines.row_switch import RowSwitcher
from baselines.speed import SpeedAwareRIBVS
from baselines.uvc import UVC

__all__ = ["IBVS", "RIBVS", "UVC", "FieldRIBVS", "FieldUVC", "RowSwitcher", "SpeedAwareRIBVS"]
