"""Env throughput on one core: env steps/s for each configuration, and the ratio of a
pybullet features step to the bare PyBullet physics steps it makes.

The robot starts centred on the row (nominal scenario, no start offset) and drives
straight with omega = 0, so the wheels run in the furrows as while following the row.

    python benchmarks/perf/bench_env.py --steps 3000 --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2
import gymnasium as gym
import numpy as np
import pybullet as p

import crowrow_env  # noqa: F401
from crowrow_env.sim.world import WHEEL_JOINTS

CENTRED = {"start": {"y": 0.0, "theta": 0.0, "jitter_y": 0.0, "jitter_theta": 0.0}}


def steps_per_s(n: int, **kwargs: object) -> float:
    env = gym.make("crowrow_env:CropRow-Nominal-Features-v1", scenario_overrides=CENTRED, **kwargs)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    t0 = time.perf_counter()
    for _ in range(n):
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset(seed=0)
    dt = time.perf_counter() - t0
    env.close()
    return n / dt


def bare_physics_steps_per_s(n: int, driven: bool = True) -> float:
    """PyBullet steps alone, in env-step equivalents (``substeps`` physics steps each).

    ``driven``: the wheel motors hold the env's straight-driving speed (v_d), as in the
    env's own steps; otherwise the motors brake the robot to rest after reset (a resting
    robot is cheaper to simulate: fewer active contacts)."""
    env = gym.make("crowrow_env:CropRow-Nominal-Features-v1", scenario_overrides=CENTRED)
    env.reset(seed=0)
    u = env.unwrapped
    world = u.plant.world
    sub = u.plant.substeps
    if driven:
        w = u.scenario.v_d / u.robot_spec.wheel_radius
        world.apply_wheel_speeds(w, w)
    t0 = time.perf_counter()
    for _ in range(n * sub):
        p.stepSimulation(physicsClientId=world.client_id)
    dt = time.perf_counter() - t0
    env.close()
    return n / dt


def io_floor_steps_per_s(n: int) -> float:
    """The PyBullet work an env step cannot avoid, and nothing else: one wheel-motor
    command, ``substeps`` physics steps and one state read (base pose and wheel joints),
    in a bare loop. Its ratio to :func:`bare_physics_steps_per_s` is the floor of the
    env's cost ratio."""
    env = gym.make("crowrow_env:CropRow-Nominal-Features-v1", scenario_overrides=CENTRED)
    env.reset(seed=0)
    u = env.unwrapped
    world = u.plant.world
    cid, rid, sub = world.client_id, world.robot_id, u.plant.substeps
    w = u.scenario.v_d / u.robot_spec.wheel_radius
    joints, forces = WHEEL_JOINTS, [u.robot_spec.torque_limit] * 2
    t0 = time.perf_counter()
    for _ in range(n):
        p.setJointMotorControlArray(rid, joints, p.VELOCITY_CONTROL, targetVelocities=(w, w),
                                    forces=forces, physicsClientId=cid)
        for _ in range(sub):
            p.stepSimulation(physicsClientId=cid)
        p.getBasePositionAndOrientation(rid, physicsClientId=cid)
        p.getJointStates(rid, joints, physicsClientId=cid)
    dt = time.perf_counter() - t0
    env.close()
    return n / dt


def reset_seconds(scenario: str, n: int = 4) -> float:
    """Median wall time (s) of ``env.reset`` over seeds 1..n (a new field each), after a
    first reset that builds the env's PyBullet world (``bench_reset.py`` does more)."""
    env = gym.make("crowrow_env:CropRow-Nominal-Features-v1", scenario=scenario)
    env.reset(seed=0)
    ts = []
    for seed in range(1, n + 1):
        t0 = time.perf_counter()
        env.reset(seed=seed)
        ts.append(time.perf_counter() - t0)
    env.close()
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    n = args.steps
    cases = {
        "bare PyBullet physics, driven (2 substeps)": lambda: bare_physics_steps_per_s(n),
        "bare PyBullet physics, at rest (2 substeps)": lambda: bare_physics_steps_per_s(
            n, driven=False),
        "PyBullet I/O floor (command, 2 steps, read)": lambda: io_floor_steps_per_s(n),
        "features, geometry, pybullet": lambda: steps_per_s(n),
        "features, geometry, kinematic": lambda: steps_per_s(n, dynamics="kinematic"),
        "rgb 84x84, pybullet": lambda: steps_per_s(n // 4, obs_type="rgb",
                                                   image_size=(84, 84)),
        "rgb 160x120, pybullet": lambda: steps_per_s(n // 4, obs_type="rgb",
                                                     image_size=(160, 120)),
        "rgb 640x480, pybullet": lambda: steps_per_s(n // 20, obs_type="rgb",
                                                     image_size=(640, 480)),
        "features, perception 640x480, pybullet": lambda: steps_per_s(
            n // 20, feature_source="perception", image_size=(640, 480)),
    }
    med = {}
    for name, fn in cases.items():
        med[name] = statistics.median(fn() for _ in range(args.repeats))
        print(f"{name:42s} {med[name]:9.0f} steps/s", flush=True)
    ratio = med["bare PyBullet physics, driven (2 substeps)"] / med[
        "features, geometry, pybullet"]
    floor = med["bare PyBullet physics, driven (2 substeps)"] / med[
        "PyBullet I/O floor (command, 2 steps, read)"]
    print(f"cost ratio features-pybullet step / bare physics: {ratio:.2f}")
    print(f"cost ratio PyBullet I/O floor / bare physics:     {floor:.2f}")
    for name in ("nominal", "paper"):
        print(f"reset, {name} (pybullet, median of 4 seeds): {reset_seconds(name):.3f} s")


if __name__ == "__main__":
    main()
