"""Reaching from farther out: success of policies on the ``wide_start`` scenario.

    python benchmarks/wide_start.py --dynamics kinematic --seeds 20
    python benchmarks/wide_start.py --dynamics pybullet --seeds 20 \
        --policies baselines:RIBVS baselines:UVC

Each draw (a test seed of the scenario) starts 0.5-2 m off the row on either side,
heading within 0.3 rad of it, with its own 20% miscalibrated camera, lag and noise.
Geometry features by default, so only the control loop is tested. Prints, per policy,
the successes (``info["is_success"]``: not terminated, row reached, RMS cross-track
error under 0.1 m over the last 10 s) and one line per failed draw with its start
pose (cross-track offset, heading relative to the row), lag and end state.
``--kwargs`` passes JSON keyword arguments to every policy's ``from_env``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import crowrow_env  # noqa: E402, F401  (registers the ids)
from crowrow_env.scenario import load_scenario  # noqa: E402
from crowrow_env.study.evaluation import run_episode, test_seeds  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policies", nargs="+",
                    default=["baselines:IBVS", "baselines:RIBVS", "baselines:UVC"])
    ap.add_argument("--scenario", default="wide_start")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--dynamics", default="kinematic", choices=["pybullet", "kinematic"])
    ap.add_argument("--feature-source", default="geometry", choices=["geometry", "perception"])
    ap.add_argument("--kwargs", default="{}", help="JSON kwargs for every policy's from_env")
    ap.add_argument("--overrides", default=None, help="JSON scenario overrides")
    args = ap.parse_args()
    overrides = json.loads(args.overrides) if args.overrides else None
    sc = load_scenario(args.scenario, overrides)
    seeds = test_seeds(sc, args.seeds)
    env = gym.make("crowrow_env:CropRow-v0", scenario=sc, dynamics=args.dynamics,
                   feature_source=args.feature_source)
    kwargs = json.loads(args.kwargs)
    print(f"scenario {sc.name}, {args.dynamics}, {args.feature_source} features, "
          f"seeds {seeds[0]}..{seeds[-1]}, kwargs {kwargs}")
    for spec in args.policies:
        t0 = time.perf_counter()
        ok, lines = 0, []
        for seed in seeds:
            res = run_episode(env, spec, seed, policy_kwargs=kwargs)
            th = float(np.asarray(res.trace["heading_error"])[0])
            success = bool(res.metrics["is_success"] > 0.5)
            ok += success
            if not success:
                ct = np.asarray(res.trace["cross_track_error"])
                lines.append(f"    seed {seed}: start ct {ct[0]:+.2f} m, heading {th:+.2f} rad,"
                             f" lag {env.unwrapped.lag:.2f} s, terminated {res.terminated}"
                             f" at t = {res.metrics['duration']:.1f} s, final ct {ct[-1]:+.2f} m")
        dt = time.perf_counter() - t0
        print(f"{spec}: {ok}/{len(seeds)} successes ({dt:.0f} s)")
        for line in lines:
            print(line)
    env.close()


if __name__ == "__main__":
    main()
