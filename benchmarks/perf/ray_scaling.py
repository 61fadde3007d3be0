"""Episodes per second on the local backend and on Ray, and the full leaderboard's
projected wall time on N cores.

``python benchmarks/perf/ray_scaling.py measure`` runs the same job set (default: 8 episodes
of ``baselines:RIBVS`` on the ``paper`` scenario, the leaderboard's ``features`` track
env, 20 s each, seeds 1,000,000 + k) on ``LocalBackend`` with 1 and 2 workers and on a
local Ray (``RayBackend``) with ``num_cpus`` 1 and 2. Per run it prints the wall time of
``run_jobs`` (process or Ray worker start-up and imports included; Ray's own start-up,
``ray.init``, is timed apart), episodes/s, the episodes' summed CPU seconds and the load
average, and checks that every run gave the same metrics for every episode.

``python benchmarks/perf/ray_scaling.py project [leaderboard.json]`` reads the per-episode
CPU seconds of a leaderboard run (default ``docs/results/leaderboard/leaderboard.json``)
and projects the wall time on N idle cores: the episodes dealt in job order to the
first free core (what ``LocalBackend``'s pool and Ray's scheduler do), and the bound
max(total / N, longest episode). Start-up costs are not in the projection.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _jobs(n: int, duration: float, scenario: str, spec: str) -> list:
    from crowrow_env.study.runner import EpisodeJob

    kw = {"obs_type": "features", "feature_source": "geometry", "dynamics": "pybullet",
          "scenario": scenario, "scenario_overrides": {"duration": duration}}
    return [EpisodeJob(spec, kw, 1_000_000 + k) for k in range(n)]


def measure(args: argparse.Namespace) -> None:
    import ray

    from crowrow_env.study.ray_backend import RayBackend
    from crowrow_env.study.runner import LocalBackend, run_jobs

    jobs = _jobs(args.episodes, args.duration, args.scenario, args.spec)
    print(f"{len(jobs)} episodes of {args.spec} on {args.scenario}, {args.duration:g} s "
          f"each (features track env); {os.cpu_count()} CPUs")
    print("| backend | workers | start-up s | wall s | episodes/s | CPU-s of episodes "
          "| load avg (1 min) before, after |")
    print("|---|---|---|---|---|---|---|")
    reference = None
    for kind, workers in [("local", w) for w in args.workers] + \
                         [("ray", w) for w in args.workers]:
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        if kind == "ray":
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     logging_level="warning")
            backend = RayBackend(num_cpus=workers, max_retries=0)
        else:
            backend = LocalBackend(workers)
        startup = time.perf_counter() - t0
        t1 = time.perf_counter()
        out = run_jobs(jobs, backend=backend, progress=False)
        wall = time.perf_counter() - t1
        if kind == "ray":
            ray.shutdown()
        failed = [o for o in out if not o.ok]
        if failed:
            sys.exit(f"{kind} x{workers}: {len(failed)} episode(s) failed: {failed[0].error}")
        metrics = [json.dumps(o.result.metrics, sort_keys=True) for o in out]
        if reference is None:
            reference = metrics
        same = "" if metrics == reference else " (METRICS DIFFER)"
        print(f"| {kind} | {workers} | {startup:.1f} | {wall:.1f} | {len(out) / wall:.3f} | "
              f"{sum(o.cpu_s for o in out):.1f} | {load0:.1f}, {os.getloadavg()[0]:.1f} "
              f"|{same}", flush=True)
    print("every run gave the same metrics for every episode"
          if reference is not None else "")


def schedule(costs: list[float], n: int) -> float:
    """Makespan (s) of ``costs`` dealt in order to the first free of ``n`` cores."""
    free = [0.0] * n
    for c in costs:
        heapq.heapreplace(free, free[0] + c)
    return max(free)


def project(args: argparse.Namespace) -> None:
    table = json.loads(Path(args.leaderboard).read_text())
    costs = [ep["cpu_s"] for track in table["tracks"].values()
             for cell in track["scenarios"].values()
             for pol in cell["policies"].values() for ep in pol["episodes"]]
    total, longest = sum(costs), max(costs)
    print(f"{args.leaderboard}: {len(costs)} episodes, {total:.0f} CPU-s in all, the "
          f"longest {longest:.1f} s; measured: {table['elapsed_s']:.0f} s wall on "
          f"{table['workers']} worker(s) (shared machine)")
    print("| cores N | projected wall (job order) | bound max(total/N, longest) |")
    print("|---|---|---|")
    for n in args.cores:
        t = schedule(costs, n)
        print(f"| {n} | {t:.0f} s ({t / 60:.1f} min) | {max(total / n, longest):.0f} s |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("measure", help="episodes/s: local 1, 2 workers; Ray 1, 2 CPUs")
    m.add_argument("--episodes", type=int, default=8)
    m.add_argument("--duration", type=float, default=20.0, help="simulated s per episode")
    m.add_argument("--scenario", default="paper")
    m.add_argument("--spec", default="baselines:RIBVS")
    m.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    m.set_defaults(fn=measure)
    q = sub.add_parser("project", help="the leaderboard's wall time on N cores")
    q.add_argument("leaderboard", nargs="?",
                   default=str(ROOT / "docs/results/leaderboard/leaderboard.json"))
    q.add_argument("--cores", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64, 128])
    q.set_defaults(fn=project)
    args = p.parse_args()
    args.fn(args)


if __name__ == "__main__":
    main()
