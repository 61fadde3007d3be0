"""The CPU cost of one leaderboard episode with the libraries' default threads and with
one thread per worker (``crowrow_env.study.runner.one_thread_per_worker``).

    python benchmarks/perf/episode_threads.py
    python benchmarks/perf/episode_threads.py --specs agents:PPOPixels --duration 10

Each spec runs the same pixels-track job (160x120 rgb, PyBullet, ``nominal``,
``miscalibrate: camera``, test seed 1,000,000) in a fresh subprocess, once with the
defaults and once after ``one_thread_per_worker()``, after a short warm-up episode (the
checkpoint load and the imports). Prints the wall and CPU seconds of each
(``EpisodeOutcome.wall_s`` and ``cpu_s``, ``time.process_time`` of the process: every
thread's CPU time) and torch's thread count.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

CHILD = """
import json, sys
one, spec, dur = sys.argv[1] == "1", sys.argv[2], float(sys.argv[3])
from crowrow_env.study.runner import EpisodeJob, one_thread_per_worker, run_job
if one:
    one_thread_per_worker()
import torch
kw = dict(scenario="nominal", obs_type="rgb", feature_source="geometry",
          dynamics="pybullet", image_size=(160, 120))
warm = EpisodeJob(spec, dict(kw, scenario_overrides={"duration": 0.5,
                                                     "miscalibrate": "camera"}), 1000000)
run_job(warm)
o = run_job(EpisodeJob(spec, dict(kw, scenario_overrides={"duration": dur,
                                                          "miscalibrate": "camera"}),
                       1000000))
print(json.dumps({"wall_s": o.wall_s, "cpu_s": o.cpu_s, "threads": torch.get_num_threads(),
                  "error": o.error}))
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--specs", nargs="+",
                   default=["agents:PPOPixels", "agents.pipeline:PerceptionRIBVS"])
    p.add_argument("--duration", type=float, default=10.0, help="simulated s per episode")
    args = p.parse_args()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    print(f"pixels track, nominal, {args.duration:g} s episode, seed 1000000; "
          f"load average before: {os.getloadavg()[0]:.2f}")
    print("| spec | threads | torch threads | wall s | CPU s |")
    print("|---|---|---|---|---|")
    for spec in args.specs:
        for one in ("0", "1"):
            out = subprocess.run([sys.executable, "-c", CHILD, one, spec, str(args.duration)],
                                 cwd=ROOT, env=env, capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            if r["error"]:
                raise SystemExit(f"{spec}: {r['error']}")
            label = "one per worker" if one == "1" else "default"
            print(f"| {spec} | {label} | {r['threads']} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} |")


if __name__ == "__main__":
    main()
