"""Benchmark the world layer: physics stepping overhead and camera rendering speed.

Usage: ``.venv/bin/python benchmarks/bench_world.py [--repeats 5] [--quick]``

* physics: bare ``p.stepSimulation`` against the env's inner loop at 100 Hz control with
  200 Hz physics (``apply_wheel_speeds`` + 2 x ``World.step`` + ``pose``), on a flat and
  a rough field; env steps/s and the cost ratio per physics step;
* rendering: frames/s at 84x84, 160x120 and 640x480 with the ground composited (the
  default) and rasterised by TinyRenderer (``rasterize_ground=True``), plus the
  half-resolution plant raster at 640x480. The camera moves along the row, so chunk
  creation and culling are included. Every figure is the median of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pybullet as p

from crowrow_env.camera import CameraModel
from crowrow_env.field import FieldConfig, generate_field
from crowrow_env.render import Renderer
from crowrow_env.world import World


def bench_physics(roughness: float, n_env: int, repeats: int) -> dict[str, float]:
    """Median per-physics-step seconds, bare and through World, and env steps/s."""
    f = generate_field(FieldConfig(terrain_roughness=roughness), np.random.default_rng(0))
    w = World(f, physics_hz=200)
    cid = w.client_id
    bare, world = [], []
    for _ in range(repeats):
        w.reset((0.0, 0.0, 0.0))
        w.apply_wheel_speeds(7.5, 7.5)
        t0 = time.perf_counter()
        for _ in range(2 * n_env):
            p.stepSimulation(physicsClientId=cid)
        bare.append((time.perf_counter() - t0) / (2 * n_env))
        w.reset((0.0, 0.0, 0.0))
        t0 = time.perf_counter()
        for k in range(n_env):
            w.apply_wheel_speeds(7.5 + 0.1 * (k & 1), 7.5)
            w.step()
            w.step()
            w.pose()
        world.append((time.perf_counter() - t0) / (2 * n_env))
    w.close()
    b, ww = statistics.median(bare), statistics.median(world)
    return {"bare_us": b * 1e6, "world_us": ww * 1e6, "ratio": ww / b,
            "env_steps_per_s": 1.0 / (2 * ww)}


def bench_render(res: tuple[int, int], frames: int, repeats: int, **kwargs) -> float:
    """Median frames/s rendering while moving along a straight row at 1.5 m/s, 30 fps."""
    f = generate_field(FieldConfig(weed_density=1.0), np.random.default_rng(0))
    r = Renderer(f, CameraModel().with_resolution(*res), **kwargs)
    r.render_pose((5.0, 0.0, 0.0))  # warm-up
    fps = []
    x = 5.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(frames):
            x += 0.05
            r.render_pose((x, 0.02, 0.03))
        fps.append(frames / (time.perf_counter() - t0))
    r.close()
    return statistics.median(fps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="fewer steps and frames")
    args = ap.parse_args()
    n_env = 1000 if args.quick else 3000
    frames = 10 if args.quick else 30

    print(f"physics: 100 Hz control, 200 Hz physics (median of {args.repeats})")
    print(f"{'terrain':10s} {'bare us/step':>13s} {'World us/step':>14s} {'ratio':>6s} "
          f"{'env steps/s':>12s}")
    for name, rough in (("flat", 0.0), ("rough", 0.04)):
        r = bench_physics(rough, n_env, args.repeats)
        print(f"{name:10s} {r['bare_us']:13.1f} {r['world_us']:14.1f} {r['ratio']:6.2f} "
              f"{r['env_steps_per_s']:12.0f}")

    print(f"\nrendering fps (median of {args.repeats} x {frames} frames)")
    print(f"{'resolution':12s} {'composited':>11s} {'rasterised':>11s} {'composited,0.5':>15s}")
    for res in ((84, 84), (160, 120), (640, 480)):
        comp = bench_render(res, frames, args.repeats)
        rast = bench_render(res, frames, args.repeats, rasterize_ground=True)
        half = bench_render(res, frames, args.repeats, render_scale=0.5) if res[0] > 200 else (
            float("nan"))
        print(f"{res[0]}x{res[1]:<8d} {comp:11.1f} {rast:11.1f} {half:15.1f}")


if __name__ == "__main__":
    main()
