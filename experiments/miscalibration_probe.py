"""Which of a seed's miscalibrated camera parameters drive a controller's behaviour:
the episode with the drawn nominal camera, the true camera, only one parameter
miscalibrated, and all but one, on the same field, lag and noise.

    python experiments/miscalibration_probe.py --seed 1000005 --policy baselines:RIBVS
    python experiments/miscalibration_probe.py --seed 1000005 --lag 0.2 --other-seeds 10

The paper scenario's per-part random streams keep the field, lag and noise fixed while
the controller's camera changes. Geometry features and PyBullet dynamics by default, so
only the control loop differs. Prints a Markdown table of the whole-run and second-half
MAD of omega, the second-half x_v RMSE and the plants damaged. ``--lag`` fixes the
actuator lag instead of the seed's draw; ``--other-seeds N`` also runs the first N test
seeds, each with its own drawn camera, at the probed seed's lag (or ``--lag``).

The "loop gain" columns are the linearised row loop's gain at the row equilibrium
(x_v = 0, y_v = H/2, theta_v = 0): d omega / d x_v and d omega / d theta_v of IBVS's
omega = -J_omega^+ (-Lambda_r e + J_v v_d) (Eqs. 12-13), feed-forward included, by
central differences, with the controller's believed camera divided by the same with
the true camera. All three laws share this part; rIBVS and UVC add their robust terms.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np

import crowrow_env  # noqa: E402, F401  (registers the ids)
from baselines import IBVS  # noqa: E402
from baselines.controller import Memory  # noqa: E402
from crowrow_env.study.evaluation import block_seeds, resolve, run_episode  # noqa: E402

NAMES = ("f", "alpha_x", "alpha_y", "t_x", "t_z", "psi")


def row_gain(camera: Any, v_d: float) -> np.ndarray:
    """(d omega / d x_v, d omega / d theta_v) of IBVS believing ``camera``, at the row
    equilibrium, by central differences (1 px, 1 mrad)."""
    ctl = IBVS(camera=camera, v_d=v_d, omega_max=np.inf)
    eq = np.array([0.0, camera.H / 2.0, 0.0, 1.0])
    out = []
    for i, h in ((0, 1.0), (2, 1e-3)):
        d = np.zeros(4)
        d[i] = h
        out.append((ctl.step(eq + d, Memory()) - ctl.step(eq - d, Memory())) / (2 * h))
    return np.array(out)


def gain_ratio(nominal: Any, true: Any, v_d: float) -> np.ndarray:
    return row_gain(nominal, v_d) / row_gain(true, v_d)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1_000_005)
    ap.add_argument("--policy", default="baselines:RIBVS")
    ap.add_argument("--scenario", default="paper")
    from crowrow_env.env import DYNAMICS, FEATURE_SOURCES

    ap.add_argument("--feature-source", default="geometry", choices=list(FEATURE_SOURCES))
    ap.add_argument("--dynamics", default="pybullet", choices=list(DYNAMICS))
    ap.add_argument("--lag", type=float, default=None, help="fixed actuator lag (s)")
    ap.add_argument("--other-seeds", type=int, default=0)
    args = ap.parse_args()
    over = {"lag": [args.lag, args.lag]} if args.lag is not None else None
    env_kwargs = {"scenario": args.scenario, "scenario_overrides": over,
                  "feature_source": args.feature_source, "dynamics": args.dynamics}
    env = gym.make("crowrow_env:CropRow-v0", **env_kwargs)
    env.reset(seed=args.seed)
    nominal, true = env.unwrapped.nominal_camera, env.unwrapped.camera
    cls = resolve(args.policy)

    def episode(camera: Any) -> dict[str, float]:
        factory = lambda e, **kw: cls.from_env(e, camera=camera)  # noqa: E731
        return run_episode(env, factory, args.seed).metrics

    variants = [("drawn nominal camera", nominal), ("true camera", true)]
    variants += [(f"only {n} miscalibrated", dataclasses.replace(true, **{n: getattr(nominal, n)}))
                 for n in NAMES]
    variants += [(f"all but {n}", dataclasses.replace(nominal, **{n: getattr(true, n)}))
                 for n in NAMES]
    factors = ", ".join(f"{n} ×{getattr(nominal, n) / getattr(true, n):.3f}" for n in NAMES)
    gx, gt = gain_ratio(nominal, true, env.unwrapped.scenario.v_d)
    print(f"{args.policy}, scenario {args.scenario}, seed {args.seed}, "
          f"λ = {env.unwrapped.lag:.3f} s; drawn factors: {factors}; "
          f"loop gain ×{gx:.2f} (e_x), ×{gt:.2f} (e_θ)\n")
    print("| controller's camera | MAD ω (rad/s) | MAD ω, 2nd half (rad/s) | "
          "RMSE x_v, 2nd half (px) | plants damaged | success |")
    print("|---|---|---|---|---|---|")
    for label, cam in variants:
        m = episode(cam)
        print(f"| {label} | {m['mad_omega']:.3f} | {m['steady_mad_omega']:.3f} | "
              f"{m['steady_rmse_x_v']:.1f} | {m['plants_damaged']:.0f} | "
              f"{'yes' if m['is_success'] else 'no'} |")
    lag = float(env.unwrapped.lag)
    seeds = block_seeds(env.unwrapped.scenario, args.other_seeds, "dev") if args.other_seeds else []
    env.close()
    if seeds:
        kwargs = {**env_kwargs, "scenario_overrides": {"lag": [lag, lag]}}
        print(f"\n{args.policy}, each seed's drawn camera, λ = {lag:.3f} s\n")
        print("| seed | loop gain, e_x | loop gain, e_θ | MAD ω, 2nd half (rad/s) | "
              "plants damaged |\n|---|---|---|---|---|")
        other = gym.make("crowrow_env:CropRow-v0", **kwargs)
        for seed in seeds:
            m = run_episode(other, args.policy, seed).metrics  # resets ``other``
            u = other.unwrapped
            gx, gt = gain_ratio(u.nominal_camera, u.camera, u.scenario.v_d)
            print(f"| {seed} | ×{gx:.2f} | ×{gt:.2f} | {m['steady_mad_omega']:.3f} | "
                  f"{m['plants_damaged']:.0f} |")
        other.close()


if __name__ == "__main__":
    main()
