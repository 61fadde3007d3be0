"""Learned agents against rIBVS on the same seeds, fields, cameras and lags.

    PYTHONPATH=$PWD python experiments/agents_vs_ribvs.py --scenario paper \
        --feature-source perception --seeds dev:5 --out results/agents/paper_dev.json

``--seeds dev:N`` takes the scenario's first N dev seeds (1,000,000 onward, the harness's
``block_seeds``); ``--seeds validation:N`` the first N validation fields (99,000 onward,
under ``split="validation"``): tune on those, never on the leaderboard's test block.
``--seeds test:N`` is read as ``dev:N`` (the same seeds, which the scenarios' dev block
holds), so that earlier commands give the same fields. The true camera is
miscalibrated (``miscalibrate: camera``) unless ``--miscalibrate belief``. Prints a
markdown table: per policy the mean and 95% CI of the RMSE of e_x (px), the MAD of
omega (rad/s), plants damaged, and the success count.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from crowrow_env.scenario import load_scenario
from crowrow_env.study.evaluation import block_seeds, evaluate, mean_ci95

KEYS = ("rmse_x_v", "mad_omega", "plants_damaged", "is_success")


def _one(job: tuple[str, int, dict]) -> tuple[str, int, dict[str, float]]:
    spec, seed, kw = job
    res = evaluate(spec, "crowrow_env:CropRow-v0", seeds=[seed], env_kwargs=kw)[0]
    return spec, seed, {k: float(res.metrics[k]) for k in KEYS}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policies", nargs="+",
                   default=["baselines:RIBVS", "agents:PPOFeatures", "agents:SACFeatures"])
    p.add_argument("--scenario", default="paper")
    from crowrow_env.env import FEATURE_SOURCES, MISCALIBRATE_MODES

    p.add_argument("--feature-source", default="geometry", choices=list(FEATURE_SOURCES))
    p.add_argument("--miscalibrate", default="camera", choices=list(MISCALIBRATE_MODES))
    p.add_argument("--seeds", default="dev:5", help="dev:N or validation:N")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args()
    which, _, n = a.seeds.partition(":")
    which = "dev" if which == "test" else which
    sc = load_scenario(a.scenario)
    kw: dict = {"scenario": a.scenario, "feature_source": a.feature_source,
                "dynamics": "pybullet", "scenario_overrides": {"miscalibrate": a.miscalibrate}}
    if which not in ("dev", "validation"):
        raise SystemExit(f"--seeds must be dev:N or validation:N, got {a.seeds!r}")
    seeds = block_seeds(sc, int(n), which)
    if which == "validation":
        kw["split"] = "validation"
    jobs = [(spec, s, kw) for spec in a.policies for s in seeds]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as pool:
        rows = list(pool.map(_one, jobs))
    wall = time.perf_counter() - t0
    table: dict[str, dict] = {}
    print(f"{a.scenario}, {a.feature_source} features, miscalibrate {a.miscalibrate}, "
          f"{which} seeds {seeds[0]}..{seeds[-1]} ({wall:.0f} s)\n")
    print("| policy | RMSE e_x (px) | MAD omega (rad/s) | plants damaged | success |")
    print("| --- | --- | --- | --- | --- |")
    for spec in a.policies:
        per = {k: [m[k] for s_, sd, m in rows if s_ == spec] for k in KEYS}
        stats = {k: mean_ci95(v) for k, v in per.items()}
        table[spec] = {"per_seed": per, "mean_ci95": stats}
        cell = [f"{stats[k][0]:.4g} ± {stats[k][1]:.2g}" for k in KEYS[:3]]
        succ = int(np.nansum(per["is_success"]))
        print(f"| {spec} | " + " | ".join(cell) + f" | {succ}/{len(seeds)} |")
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"scenario": a.scenario, "feature_source": a.feature_source,
                                     "miscalibrate": a.miscalibrate, "seeds": seeds,
                                     "wall_s": wall, "policies": table}, indent=2))


if __name__ == "__main__":
    main()
