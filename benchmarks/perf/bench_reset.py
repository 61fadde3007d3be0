"""Reset time of ``CropRowEnv``: the median over ``--repeats`` resets (new seeds each), per
scenario, features observations and PyBullet dynamics unless told otherwise.

Each reset is timed twice: wall clock (``perf_counter``) and this process's CPU time
(``process_time``), which a busy shared machine inflates less. One warm-up reset comes
first (it builds the env's PyBullet world).

    python benchmarks/perf/bench_reset.py --repeats 30
    python benchmarks/perf/bench_reset.py --obs-type rgb --scenarios paper
    python benchmarks/perf/bench_reset.py --compare /path/to/other/checkout

``--compare`` runs the same measurement on another checkout of the package (a child
process with that checkout first on ``sys.path``) right after this one's, so both sets
of figures come from one run on the same machine state.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def measure(scenarios: list[str], repeats: int, obs_type: str, dynamics: str,
            parts: bool) -> dict[str, dict[str, float]]:
    from crowrow_env.env import CropRowEnv

    out = {}
    for name in scenarios:
        env = CropRowEnv(scenario=name, obs_type=obs_type, dynamics=dynamics)
        env.reset(seed=0)
        wall, cpu = [], []
        for seed in range(1, repeats + 1):
            t0, c0 = time.perf_counter(), time.process_time()
            env.reset(seed=seed)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        row = {"wall_ms": 1e3 * statistics.median(wall), "cpu_ms": 1e3 * statistics.median(cpu)}
        if parts:
            row.update(_parts(env, name, repeats))
        out[name] = row
        env.close()
    return out


def _parts(env: object, name: str, repeats: int) -> dict[str, float]:
    """Median CPU ms of the reset's main parts: the field (terrain included), the
    world's reset (client emptied, ground window and robot rebuilt), and one ground
    window rebuild as :meth:`World.follow` makes while driving."""
    import numpy as np

    from crowrow_env.sim.field import generate_field

    cfg = env.scenario.field  # type: ignore[attr-defined]
    field_ms = []
    for seed in range(repeats):
        c0 = time.process_time()
        generate_field(cfg, np.random.default_rng(seed))
        field_ms.append(1e3 * (time.process_time() - c0))
    res = {"field_cpu_ms": statistics.median(field_ms)}
    world = getattr(getattr(env, "_dyn", None), "world", None)
    if world is not None:
        pose = env.scenario.start  # type: ignore[attr-defined]
        ms = []
        for _ in range(repeats):
            c0 = time.process_time()
            world.reset((pose.x, pose.y, pose.theta))
            ms.append(1e3 * (time.process_time() - c0))
        res["world_reset_cpu_ms"] = statistics.median(ms)
        if world.terrain_window is not None:
            ms = []
            for k in range(repeats):
                c0 = time.process_time()
                world._build_window(pose.x + 3.0 * k, pose.y, pose.theta)
                ms.append(1e3 * (time.process_time() - c0))
            res["window_rebuild_cpu_ms"] = statistics.median(ms)
            world.reset((pose.x, pose.y, pose.theta))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["paper", "rough", "nominal"])
    ap.add_argument("--repeats", type=int, default=30)
    from crowrow_env.env import DYNAMICS, OBS_TYPES

    ap.add_argument("--obs-type", default="features", choices=list(OBS_TYPES))
    ap.add_argument("--dynamics", default="pybullet", choices=list(DYNAMICS))
    ap.add_argument("--parts", action="store_true", help="also time the reset's parts")
    ap.add_argument("--compare", type=Path, help="another checkout to measure after this one")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    res = measure(a.scenarios, a.repeats, a.obs_type, a.dynamics, a.parts)
    if a.json:
        print(json.dumps(res))
        return
    runs = {"this checkout": res}
    if a.compare is not None:
        cmd = [sys.executable, __file__, "--json", "--repeats", str(a.repeats),
               "--obs-type", a.obs_type, "--dynamics", a.dynamics, "--scenarios", *a.scenarios]
        env = {**os.environ, "PYTHONPATH": str(a.compare.resolve())}
        text = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True,
                              cwd=a.compare).stdout
        runs[str(a.compare)] = json.loads(text.strip().splitlines()[-1])
    print(f"median reset time over {a.repeats} resets, obs_type={a.obs_type}, "
          f"dynamics={a.dynamics}")
    for label, r in runs.items():
        print(f"  {label}:")
        for name, row in r.items():
            print(f"    {name:10s} " + "  ".join(f"{k} {v:7.1f}" for k, v in row.items()))


if __name__ == "__main__":
    main()
