"""What one episode of the leaderboard's ``field`` track costs: CPU seconds per field.

Each episode is one job of the track (``EpisodeJob(..., episode="field")``: the whole
field driven by the policy with interventions, ``crowrow_env.study.field.field_job``),
with the track's env kwargs (geometry features, PyBullet, the true camera
miscalibrated), on VALIDATION seeds (the test block is the leaderboard's). Prints per
field the CPU and wall seconds, the control steps and the field metrics.

    python benchmarks/perf/field_episode_cost.py --seeds 2
"""

from __future__ import annotations

import argparse
import json

from crowrow_env.study.runner import EpisodeJob, run_job

TRACK_ENV = {"task": "field", "obs_type": "field_features", "feature_source": "geometry",
             "dynamics": "pybullet"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default="baselines:RowSwitcher")
    ap.add_argument("--scenarios", nargs="+", default=["field", "field_gaps"])
    ap.add_argument("--seeds", type=int, default=2, help="validation seeds 99,000 on")
    a = ap.parse_args()
    for sc in a.scenarios:
        for seed in range(99_000, 99_000 + a.seeds):
            kw = {**TRACK_ENV, "scenario": sc, "scenario_overrides": {"miscalibrate": "camera"}}
            o = run_job(EpisodeJob(a.policy, kw, seed, episode="field"))
            if o.result is None:
                print(sc, seed, "FAILED", (o.error or "").splitlines()[:1])
                continue
            print(f"{sc} {seed}: cpu_s {o.cpu_s:.2f}, wall_s {o.wall_s:.2f}, steps "
                  f"{o.result.steps}", json.dumps({k: round(v, 4) for k, v in
                                                   o.result.metrics.items()}), flush=True)


if __name__ == "__main__":
    main()
