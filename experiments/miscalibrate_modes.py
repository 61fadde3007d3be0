"""The analytic laws under the two miscalibration modes, with the success rule's numbers.

For each law and each ``miscalibrate`` mode (``belief``: the controllers believe a drawn
camera; ``camera``: the true camera is drawn and they believe the nominal one), run the
scenario's test seeds through :func:`crowrow_env.study.evaluation.evaluate` and print,
per episode, success (the env's rule) and the values it judges over the last
``success.window`` s: RMS cross-track error, MAD of the applied omega, plants damaged
per 100 m; and ``rms_only``, what the RMS bound alone would say.

    python experiments/miscalibrate_modes.py --scenario paper --seeds 5
    python experiments/miscalibrate_modes.py --laws RIBVS --modes belief --first 1000005 \\
        --seeds 1 --feature-source perception
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from crowrow_env.scenario import load_scenario
from crowrow_env.study.evaluation import evaluate


def window_metrics(trace: dict[str, np.ndarray], window: float, dt: float) -> dict[str, float]:
    """The success rule's values over the last ``window`` s of a trace (as RowTask)."""
    n = max(1, int(round(window / dt)))
    ct, om = trace["cross_track_error"][-n:], trace["omega"][-n:]
    dmg = np.concatenate([[0.0], trace["plants_damaged"]])
    dist = np.concatenate([[0.0], trace["distance"]])
    k = max(0, len(dmg) - 1 - n)
    d_dist = dist[-1] - dist[k]
    return {"rms_cross_track": float(np.sqrt(np.mean(ct * ct))),
            "mad_omega": float(np.mean(np.abs(om - om.mean()))),
            "damage_per_100m": float(100 * (dmg[-1] - dmg[k]) / d_dist) if d_dist > 0
            else float("nan")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--laws", default="RIBVS,UVC", help="comma-separated baselines")
    ap.add_argument("--modes", default="belief,camera")
    ap.add_argument("--seeds", type=int, default=5, help="how many test seeds")
    ap.add_argument("--first", type=int, default=None, help="first seed (default: the "
                    "scenario's first test seed)")
    ap.add_argument("--feature-source", default="geometry", choices=("geometry", "perception"))
    ap.add_argument("--dynamics", default="pybullet", choices=("pybullet", "kinematic"))
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    first = sc.seeds.dev[0] if args.first is None else args.first
    seeds = list(range(first, first + args.seeds))
    print("| law | mode | seed | success | rms_only | RMS ct (m) | MAD omega (rad/s) "
          "| dmg/100 m | term |")
    print("|---|---|---|---|---|---|---|---|---|")
    for law in args.laws.split(","):
        for mode in args.modes.split(","):
            t0 = time.perf_counter()
            res = evaluate(f"baselines:{law}", seeds=seeds, env_kwargs={
                "scenario": args.scenario, "feature_source": args.feature_source,
                "dynamics": args.dynamics, "scenario_overrides": {"miscalibrate": mode}})
            ok = 0
            for r in res:
                m = window_metrics(r.trace, sc.success.window, sc.control_dt)
                succ = bool(r.trace["is_success"][0] > 0.5)
                rms_only = (not r.terminated) and m["rms_cross_track"] < 0.1
                ok += succ
                print(f"| {law} | {mode} | {r.seed} | {'yes' if succ else 'no'} | "
                      f"{'yes' if rms_only else 'no'} | {m['rms_cross_track']:.3f} | "
                      f"{m['mad_omega']:.3f} | {m['damage_per_100m']:.0f} | "
                      f"{'yes' if r.terminated else 'no'} |", flush=True)
            print(f"<!-- {law} {mode}: {ok}/{len(res)} successes, "
                  f"{time.perf_counter() - t0:.0f} s -->", flush=True)


if __name__ == "__main__":
    main()
