"""Reaching from farther out: success of policies on the ``wide_start`` scenario.

    python experiments/wide_start.py --dynamics kinematic --seeds 20
    python experiments/wide_start.py --dynamics pybullet --seeds 20 \
        --policies baselines:RIBVS baselines:UVC

Each draw (a test seed of the scenario) starts 0.5-2 m off the row on either side,
heading within 0.3 rad of it, with its own 20% miscalibrated camera, lag and noise.
Geometry features by default, so only the control loop is tested. Prints, per policy,
the successes (``info["is_success"]``: not terminated, row reached, RMS cross-track
error under 0.1 m over the last 10 s) and one line per failed draw with its start
pose (cross-track offset, heading relative to the row), lag, end state and the three
measured values of the success rule over the last 10 s (RMS cross-track error, MAD of
omega, plants damaged per 100 m; ``info["success_metrics"]``).
``--kwargs`` passes JSON keyword arguments to every policy's ``from_env``;
``--only SEED ...`` runs only those seeds of the test range (to look at failures again).
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import crowrow_env  # noqa: E402, F401  (registers the ids)
from crowrow_env.scenario import load_scenario  # noqa: E402
from crowrow_env.study.evaluation import block_seeds, run_episode  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policies", nargs="+",
                    default=["baselines:IBVS", "baselines:RIBVS", "baselines:UVC"])
    ap.add_argument("--scenario", default="wide_start")
    ap.add_argument("--seeds", type=int, default=20)
    from crowrow_env.env import DYNAMICS, FEATURE_SOURCES

    ap.add_argument("--dynamics", default="kinematic", choices=list(DYNAMICS))
    ap.add_argument("--feature-source", default="geometry", choices=list(FEATURE_SOURCES))
    ap.add_argument("--kwargs", default="{}", help="JSON kwargs for every policy's from_env")
    ap.add_argument("--overrides", default=None, help="JSON scenario overrides")
    ap.add_argument("--only", type=int, nargs="+", default=None,
                    help="run only these seeds (each must lie in the --seeds test range)")
    args = ap.parse_args()
    overrides = json.loads(args.overrides) if args.overrides else None
    sc = load_scenario(args.scenario, overrides)
    seeds = block_seeds(sc, args.seeds, "dev")
    if args.only:
        missing = sorted(set(args.only) - set(seeds))
        if missing:
            ap.error(f"--only seeds {missing} are not among the {args.seeds} test seeds "
                     f"{seeds[0]}..{seeds[-1]}")
        seeds = [s for s in seeds if s in set(args.only)]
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
                sm = env.unwrapped.task.success_metrics()
                lines.append(f"    seed {seed}: start ct {ct[0]:+.2f} m, heading {th:+.2f} rad,"
                             f" lag {env.unwrapped.lag:.2f} s, terminated {res.terminated}"
                             f" at t = {res.metrics['duration']:.1f} s, final ct {ct[-1]:+.2f} m;"
                             f" last 10 s: RMS ct {sm['rms_cross_track']:.3f} m, MAD omega"
                             f" {sm['mad_omega']:.3f} rad/s, damage"
                             f" {sm['damage_per_100m']:.0f} /100 m")
        dt = time.perf_counter() - t0
        print(f"{spec}: {ok}/{len(seeds)} successes ({dt:.0f} s)")
        for line in lines:
            print(line)
    env.close()


if __name__ == "__main__":
    main()
