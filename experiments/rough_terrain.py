"""Closed-loop row following on rough ground with PyBullet dynamics: does the robot keep
all four wheels on the ground and its yaw under control?

For each baseline (IBVS, rIBVS, UVC) on the ``paper`` scenario (test split, geometry
features, ``dynamics="pybullet"``) and on the same scenario with flat ground
(``terrain_roughness = 0``), runs ``--seeds`` test seeds for the scenario's 60 s and
reports per controller:

* ``ok``: successes (``info["is_success"]``), ``term``: terminated episodes;
* ``rms_ct``: RMS cross-track error (m) over the last 20 s (mean over episodes);
* ``max|roll|``: the largest base roll (deg) over all episodes;
* ``contact L/R/cL/cR``: fraction of control steps in which the left / right drive
  wheel and the left / right castor touch the terrain (``p.getContactPoints``, sampled
  after every control step), mean over episodes, and the smallest per-episode fraction;
* ``Fz_min``: the smallest per-episode mean normal force (N) of any wheel.

Usage::

    taskset -c 0,1 .venv/bin/python experiments/rough_terrain.py --seeds 5 --jobs 2

``--robot`` picks an ablation of the robot (all at the scenario's row spacing):
``default`` (rocking rear axle + compliant tyres and castors), ``rigid-chassis`` (castors
fixed to the chassis, compliant contacts), ``rigid-contacts`` (rocking axle, Bullet's
rigid contacts) and ``legacy`` (both off: the robot before the fix, but on the
internal-edge heightfield). ``--spec name=value`` overrides any ``RobotSpec`` field.

Wheels are found by LINK NAME (``left_wheel``, ``right_wheel``, ``left_castor``,
``right_castor``), so the script runs on any version of the robot URDF.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import time
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p

CONTROLLERS = {"IBVS": "baselines.ibvs:IBVS", "rIBVS": "baselines.ribvs:RIBVS",
               "UVC": "baselines.uvc:UVC"}
WHEELS = ("left_wheel", "right_wheel", "left_castor", "right_castor")
TERRAINS = {"paper": {}, "flat": {"field": {"terrain_roughness": 0.0}}}
RIGID_CONTACTS = {"tyre_stiffness": 0.0, "tyre_damping": 0.0, "castor_stiffness": 0.0,
                  "castor_damping": 0.0}
ROBOTS: dict[str, dict[str, Any]] = {
    "default": {}, "rigid-chassis": {"rear_pivot": False},
    "rigid-contacts": dict(RIGID_CONTACTS),
    "legacy": {"rear_pivot": False, **RIGID_CONTACTS}}


def robot_spec(track: float, robot: str, overrides: dict[str, Any]) -> Any:
    """The RobotSpec of ablation ``robot`` with ``overrides`` (None: the env's default,
    which also runs on robot versions without these fields)."""
    fields = {**ROBOTS[robot], **overrides}
    if not fields:
        return None
    from crowrow_env.sim.robot import RobotSpec

    return RobotSpec(track=track, **fields)


class ContactProbe(gym.Wrapper):
    """After every env step, records which wheels touch the terrain, their normal
    forces and the base roll."""

    def reset(self, **kwargs: Any) -> Any:
        out = self.env.reset(**kwargs)
        world = self.env.unwrapped.plant.world
        rid, cid = world.robot_id, world.client_id
        names = {p.getJointInfo(rid, j, physicsClientId=cid)[12].decode(): j
                 for j in range(p.getNumJoints(rid, physicsClientId=cid))}
        self._links = [names[n] for n in WHEELS]
        self._world = world
        self.contact: list[list[bool]] = []
        self.force: list[list[float]] = []
        self.roll: list[float] = []
        return out

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        w = self._world
        rid, cid, tid = w.robot_id, w.client_id, w.terrain_id
        row_c, row_f = [], []
        for link in self._links:
            cps = p.getContactPoints(rid, tid, link, -1, physicsClientId=cid)
            f = sum(c[9] for c in cps)
            row_c.append(bool(cps) and f > 0.0)
            row_f.append(f)
        self.contact.append(row_c)
        self.force.append(row_f)
        self.roll.append(w.full_state().rpy[0])
        return out


def run_one(job: tuple[str, str, int, str, dict[str, Any]]) -> dict[str, Any]:
    """One episode: (terrain, controller, test seed index, robot ablation, spec
    overrides) -> its figures."""
    from crowrow_env.scenario import load_scenario
    from crowrow_env.study.evaluation import run_episode

    terrain, ctrl, seed, robot, overrides = job
    spacing = load_scenario("paper").field.row_spacing
    kwargs: dict[str, Any] = {}
    spec = robot_spec(spacing, robot, overrides)
    if spec is not None:
        kwargs["robot"] = spec
    env = ContactProbe(gym.make("crowrow_env:CropRow-v0", scenario="paper", split="test",
                                dynamics="pybullet", scenario_overrides=TERRAINS[terrain],
                                **kwargs))
    try:
        res = run_episode(env, CONTROLLERS[ctrl], seed)
        t = res.trace["t"]
        ct = res.trace["cross_track_error"] if "cross_track_error" in res.trace else None
        if ct is None:
            raise KeyError(f"trace has no cross_track_error: {sorted(res.trace)}")
        tail = ct[t >= t[-1] - 20.0]
        contact = np.asarray(env.contact, dtype=float)
        force = np.asarray(env.force, dtype=float)
        return {
            "terrain": terrain, "ctrl": ctrl, "seed": seed,
            "success": bool(res.trace["is_success"][0] > 0.5),
            "terminated": res.terminated, "duration": float(t[-1]),
            "rms_ct": float(np.sqrt(np.mean(tail * tail))),
            "max_roll": float(np.max(np.abs(env.roll))),
            "contact": contact.mean(axis=0).tolist(),
            "force": force.mean(axis=0).tolist(),
        }
    finally:
        env.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="test seeds per controller")
    ap.add_argument("--seed-list", default="", help="explicit test seed indices, e.g. 1,3")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--terrain", choices=("both", *TERRAINS), default="both")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--robot", choices=tuple(ROBOTS), default="default")
    ap.add_argument("--spec", action="append", default=[], metavar="NAME=VALUE",
                    help="override a RobotSpec field (repeatable)")
    ap.add_argument("--verbose", action="store_true", help="print every episode")
    args = ap.parse_args()
    overrides: dict[str, Any] = {}
    for item in args.spec:
        name, _, value = item.partition("=")
        overrides[name] = value.lower() == "true" if value.lower() in ("true", "false") \
            else float(value)
    terrains = list(TERRAINS) if args.terrain == "both" else [args.terrain]
    ctrls = args.controllers.split(",")
    bad = [c for c in ctrls if c not in CONTROLLERS]
    if bad:
        ap.error(f"unknown controllers {bad}; choose from {list(CONTROLLERS)}")
    seeds = ([int(v) for v in args.seed_list.split(",")] if args.seed_list
             else list(range(args.seeds)))
    jobs = [(t, c, s, args.robot, overrides) for t in terrains for c in ctrls
            for s in seeds]
    t0 = time.perf_counter()
    if args.jobs > 1:
        with mp.get_context("spawn").Pool(args.jobs) as pool:
            results = pool.map(run_one, jobs, chunksize=1)
    else:
        results = [run_one(j) for j in jobs]
    if args.verbose:
        for r in results:
            c = " ".join(f"{v:.3f}" for v in r["contact"])
            print(f"{r['terrain']:6s} {r['ctrl']:6s} seed {r['seed']}: ok={r['success']} "
                  f"term={r['terminated']} T={r['duration']:.1f}s rms_ct={r['rms_ct']:.4f} "
                  f"max|roll|={math.degrees(r['max_roll']):.2f} contact {c} "
                  f"Fz {' '.join(f'{v:.0f}' for v in r['force'])}")
    extra = "".join(f", {k}={v}" for k, v in overrides.items())
    print(f"paper scenario, test seeds {seeds}, geometry features, pybullet "
          f"dynamics, robot {args.robot}{extra}, {time.perf_counter() - t0:.0f} s wall\n")
    print("| terrain | controller | ok | term | rms_ct last 20 s (m) | max abs roll (deg) "
          "| contact L / R / castor L / castor R (mean; min) | min mean Fz (N) |")
    print("|---|---|---|---|---|---|---|---|")
    for t in terrains:
        for c in ctrls:
            rs = [r for r in results if r["terrain"] == t and r["ctrl"] == c]
            n = len(rs)
            con = np.array([r["contact"] for r in rs])
            fz = np.array([r["force"] for r in rs])
            cells = " / ".join(f"{m:.3f}" for m in con.mean(axis=0))
            mins = " / ".join(f"{m:.3f}" for m in con.min(axis=0))
            print(f"| {t} | {c} | {sum(r['success'] for r in rs)}/{n} | "
                  f"{sum(r['terminated'] for r in rs)}/{n} | "
                  f"{np.mean([r['rms_ct'] for r in rs]):.4f} | "
                  f"{math.degrees(max(r['max_roll'] for r in rs)):.2f} | "
                  f"{cells}; {mins} | {fz.min():.0f} |")


if __name__ == "__main__":
    main()
