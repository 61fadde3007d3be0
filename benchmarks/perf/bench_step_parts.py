"""Where a PyBullet features step spends its time beyond the bare physics, on one core.

Each part of ``CropRowEnv.step`` is stubbed out in turn (the camera frame, the crop-damage
sweep, the reward terms, the action check) and the step re-timed in the same process;
the time inside ``p.stepSimulation`` during env steps is measured separately (Python run
between physics steps makes the physics itself slower). Also timed: the bare physics
(2 ``stepSimulation`` calls per env step, robot driven at v_d) and a loop that makes only
the PyBullet calls a step needs plus the ``info`` dict the env contract requires.

    taskset -c 0 python benchmarks/perf/bench_step_parts.py --steps 3000 --repeats 5
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p

import crowrow_env  # noqa: F401
from crowrow_env import env as env_mod
from crowrow_env import world as world_mod
from crowrow_env.sim.world import WHEEL_JOINTS

CENTRED = {"start": {"y": 0.0, "theta": 0.0, "jitter_y": 0.0, "jitter_theta": 0.0}}


def _patched(obj: Any, name: str, value: Any) -> Callable[[], None]:
    old = getattr(obj, name)
    setattr(obj, name, value)
    return lambda: setattr(obj, name, old)


STUBS: dict[str, Callable[[], Callable[[], None]]] = {
    "full step": lambda: (lambda: None),
    "without the camera frame": lambda: _patched(env_mod.CropRowEnv, "_frame",
                                                 lambda self, pose: None),
    "without the damage sweep": lambda: _patched(world_mod.World, "check_damage_at",
                                                 lambda self, x, y, th: 0),
    "without the reward terms": lambda: _patched(env_mod, "reward_terms",
                                                 lambda w, **k: {"sum": 0.0}),
    "without the action check": lambda: _patched(env_mod.CropRowEnv, "_wheel_commands",
                                                 lambda self, a: (7.5, 7.5, False)),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    n = args.steps
    env = gym.make("crowrow_env:CropRow-Nominal-Features-v1", scenario_overrides=CENTRED)
    u = env.unwrapped
    a = np.zeros(1, np.float32)
    inside = [0.0]
    step_sim = p.stepSimulation

    def timed_step_sim(physicsClientId: int) -> None:  # noqa: N803 (PyBullet's name)
        t0 = time.perf_counter()
        step_sim(physicsClientId=physicsClientId)
        inside[0] += time.perf_counter() - t0

    def env_us(stub: str, count_physics: bool = False) -> float:
        env.reset(seed=0)
        undo = STUBS[stub]()
        if count_physics:
            undo_p = _patched(world_mod.p, "stepSimulation", timed_step_sim)
        inside[0] = 0.0
        t0 = time.perf_counter()
        for _ in range(n):
            u.step(a)
        dt = time.perf_counter() - t0
        undo()
        if count_physics:
            undo_p()
        return (inside[0] if count_physics else dt) / n * 1e6

    def floor_us(with_info: bool) -> float:
        env.reset(seed=0)
        world = u.plant.world
        cid, rid = world.client_id, world.robot_id
        w = u.scenario.v_d / u.robot_spec.wheel_radius
        forces = [u.robot_spec.torque_limit] * 2
        ft = fm = np.zeros(4, np.float32)
        t0 = time.perf_counter()
        for k in range(n):
            x = a.tolist()[0]
            if not math.isfinite(x):
                raise ValueError
            p.setJointMotorControlArray(rid, WHEEL_JOINTS, p.VELOCITY_CONTROL,
                                        targetVelocities=(w - x, w + x), forces=forces,
                                        physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
            pos, q = p.getBasePositionAndOrientation(rid, physicsClientId=cid)
            (_, wl, _, _), (_, wr, _, _) = p.getJointStates(rid, WHEEL_JOINTS,
                                                            physicsClientId=cid)
            if with_info:  # the contract's info keys, with stand-in values
                qx, qy, qz, qw = q
                yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
                v, om = 0.1 * (wl + wr), 0.2 * (wr - wl)
                r = -pos[1] * pos[1] - yaw * yaw - om * om
                terms = dict.fromkeys("abcdefgh", r)
                _ = {"t": k * 0.01, "pose": (pos[0], pos[1], yaw), "cross_track_error": pos[1],
                     "heading_error": yaw, "features_true": ft.copy(),
                     "features_measured": fm.copy(), "primitive": "row",
                     "wheel_speeds": (wl, wr), "v": v, "omega": om, "plants_damaged": 0,
                     "distance": 0.0, "arc_length": pos[0], "reward_terms": terms,
                     "action_clipped": False, "tipped_over": False,
                     "wheel_commands": (wl, wr)}, fm.copy(), sum(terms.values())
        return (time.perf_counter() - t0) / n * 1e6

    def bare_us() -> float:
        env.reset(seed=0)
        world = u.plant.world
        w = u.scenario.v_d / u.robot_spec.wheel_radius
        world.apply_wheel_speeds(w, w)
        t0 = time.perf_counter()
        for _ in range(2 * n):
            p.stepSimulation(physicsClientId=world.client_id)
        return (time.perf_counter() - t0) / n * 1e6

    cases: dict[str, Callable[[], float]] = {"bare physics": bare_us}
    cases.update({s: (lambda s=s: env_us(s)) for s in STUBS})
    cases["physics inside the full step"] = lambda: env_us("full step", count_physics=True)
    cases["floor: commands, physics, state read"] = lambda: floor_us(False)
    cases["floor + the info dict and reward sum"] = lambda: floor_us(True)
    res: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.repeats):  # interleaved rounds: drift hits every case alike
        for k, fn in cases.items():
            res[k].append(fn())
    env.close()
    med = {k: statistics.median(v) for k, v in res.items()}
    bare = med["bare physics"]
    print(f"one core, {n} env steps x {args.repeats} rounds, median us per env step\n")
    print("| case | us/step | vs bare physics |")
    print("|---|---|---|")
    for k, v in med.items():
        print(f"| {k} | {v:.1f} | {v / bare:.2f}x |")


if __name__ == "__main__":
    main()
