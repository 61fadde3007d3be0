"""RSS growth per reset of an rgb env (docs/reliability.md).

    PYTHONPATH=$PWD python benchmarks/perf/mem_rgb_resets.py N [kinematic|pybullet] [--trim]

Builds ``CropRowEnv("nominal", obs_type="rgb", image_size=(64, 48))``, makes 10 warm-up
resets, then N more, and prints the RSS (``VmRSS`` of /proc/self/status, MB) before and
after, the growth per reset (KB), and the growth of the gc-tracked Python objects (lists,
dicts, ...) per reset. ``--trim`` calls glibc's ``malloc_trim(0)`` after each reset
(Linux).
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import time

from crowrow_env.env import CropRowEnv


def rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("n", type=int)
    ap.add_argument("dynamics", nargs="?", default="kinematic")
    ap.add_argument("--trim", action="store_true")
    args = ap.parse_args()
    trim = ctypes.CDLL("libc.so.6").malloc_trim if args.trim else None
    env = CropRowEnv("nominal", obs_type="rgb", image_size=(64, 48), dynamics=args.dynamics)
    for i in range(10):
        env.reset(seed=i)
    gc.collect()
    n0, r0, t0 = len(gc.get_objects()), rss_mb(), time.perf_counter()
    for i in range(args.n):
        env.reset(seed=i)
        if trim is not None:
            trim(0)
    r1, dt = rss_mb(), time.perf_counter() - t0
    gc.collect()
    n1 = len(gc.get_objects())
    print(f"{args.dynamics}: after warm-up {r0:.1f} MB, after {args.n} more resets "
          f"{r1:.1f} MB: {(r1 - r0) * 1024 / args.n:.1f} KB/reset, "
          f"{(n1 - n0) / args.n:.0f} gc-tracked objects/reset, {dt:.1f} s")
    env.close()


if __name__ == "__main__":
    main()
