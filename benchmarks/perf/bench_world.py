"""Benchmark the world layer: physics stepping overhead and camera rendering speed.

Usage: ``.venv/bin/python benchmarks/perf/bench_world.py [--repeats 5] [--quick]
[--physics-only]``

* physics: bare ``p.stepSimulation`` against the env's inner loop at 100 Hz control with
  200 Hz physics (``apply_wheel_speeds`` + 2 x ``World.step`` + ``pose``), on a flat and
  a rough field, for the default robot (rocking rear axle, compliant tyres) and the
  ``legacy`` one (castors rigid on the chassis, rigid contacts; skipped where
  ``RobotSpec`` has no such fields); env steps/s, the cost ratio per physics step, and
  the time to build a ``World`` on the paper scenario's field (every env reset does);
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

from crowrow_env.sim.field import FieldConfig, generate_field
from crowrow_env.sim.robot import RobotSpec
from crowrow_env.sim.world import World
from crowrow_env.vision.camera import CameraModel
from crowrow_env.vision.render import Renderer

LEGACY = {"rear_pivot": False, "tyre_stiffness": 0.0, "tyre_damping": 0.0,
          "castor_stiffness": 0.0, "castor_damping": 0.0}


def legacy_spec() -> RobotSpec | None:
    """The robot before the rocking axle and compliant contacts (None if this version
    of RobotSpec has no such fields)."""
    try:
        return RobotSpec(**LEGACY)
    except TypeError:
        return None


def bench_physics(roughness: float, n_env: int, repeats: int,
                  spec: RobotSpec | None = None) -> dict[str, float]:
    """Median per-physics-step seconds, bare and through World, and env steps/s."""
    f = generate_field(FieldConfig(terrain_roughness=roughness), np.random.default_rng(0))
    w = World(f, spec, physics_hz=200)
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


def bench_build(repeats: int, spec: RobotSpec | None = None) -> float:
    """Median seconds to build a World on the paper scenario's field."""
    from crowrow_env.scenario import load_scenario

    f = generate_field(load_scenario("paper").field, np.random.default_rng(0))
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        World(f, spec).close()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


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
    ap.add_argument("--physics-only", action="store_true", help="skip the rendering table")
    args = ap.parse_args()
    n_env = 1000 if args.quick else 3000
    frames = 10 if args.quick else 30

    robots: list[tuple[str, RobotSpec | None]] = [("default", None)]
    legacy = legacy_spec()
    if legacy is not None:
        robots.append(("legacy", legacy))
    print(f"physics: 100 Hz control, 200 Hz physics (median of {args.repeats})")
    print(f"{'terrain':8s} {'robot':8s} {'bare us/step':>13s} {'World us/step':>14s} "
          f"{'ratio':>6s} {'env steps/s':>12s} {'bare env steps/s':>17s}")
    for name, rough in (("flat", 0.0), ("rough", 0.04)):
        for rname, spec in robots:
            r = bench_physics(rough, n_env, args.repeats, spec)
            print(f"{name:8s} {rname:8s} {r['bare_us']:13.1f} {r['world_us']:14.1f} "
                  f"{r['ratio']:6.2f} {r['env_steps_per_s']:12.0f} "
                  f"{1e6 / (2 * r['bare_us']):17.0f}")
    for rname, spec in robots:
        print(f"World() on the paper field, robot {rname}: "
              f"{bench_build(max(1, args.repeats // 2), spec):.2f} s")
    if args.physics_only:
        return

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
