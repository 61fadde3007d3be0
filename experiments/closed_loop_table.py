"""The core issue's closed-loop table: IBVS / rIBVS / UVC in the kinematic harness,
nominal and perturbed (20% miscalibration, lambda = 0.3 s, noise 2 px / 0.01 rad), at
v_d = 1.5 m/s for 60 s from y = 1 m (P first on a side column).

    python experiments/closed_loop_table.py --seeds 5
"""

from __future__ import annotations

import argparse

import numpy as np

from baselines import IBVS, RIBVS, UVC
from crowrow_env.scenario import Scenario
from crowrow_env.study.evaluation import mean_ci95
from crowrow_env.study.harness import HarnessConfig, run_closed_loop
from crowrow_env.study.metrics import episode_metrics
from crowrow_env.vision.camera import CameraModel

KEYS = ("rmse_x_v", "rmse_y_v", "rmse_theta_v", "mad_omega", "mad_omega_wheels",
        "rms_cross_track")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    cam = CameraModel()
    print("| controller | case | followed (last 20 s) | " + " | ".join(KEYS) + " |")
    print("|---|---|---|" + "---|" * len(KEYS))
    for name, cls in (("IBVS", IBVS), ("rIBVS", RIBVS), ("UVC", UVC)):
        for case in ("nominal", "perturbed"):
            rows, ok = [], 0
            for seed in range(args.seeds):
                if case == "nominal":
                    nom, cfg = cam, HarnessConfig()
                else:
                    nom = cam.miscalibrated(0.2, np.random.default_rng(seed))
                    cfg = HarnessConfig.from_scenario(
                        Scenario(), start_pose=(0.0, 1.0, 0.0), lag=0.3,
                        noise={"px": 2.0, "rad": 0.01})
                tr = run_closed_loop(cls(camera=nom), cam, cfg, seed=seed)
                f = tr["features_true"][tr["t"] >= 40.0]
                ok += bool(f[:, 3].min() > 0 and np.abs(f[:, 0]).max() < 5
                           and np.abs(f[:, 2]).max() < 0.02)
                rows.append(episode_metrics(tr, cam.H))
            cells = []
            for k in KEYS:
                m, ci = mean_ci95([r[k] for r in rows])
                cells.append(f"{m:.4g} ± {ci:.2g}")
            print(f"| {name} | {case} | {ok}/{args.seeds} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
