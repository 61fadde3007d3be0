"""The whole-field env's step rate and reset time beside the row env's, in one run.

Both with geometry features on PyBullet, on the same ``field`` scenario (the same
ground, relief and plants), the robot driving straight (omega = 0) from a centred start
along the first row (1,800 steps stay inside it: 18 s at 1.5 m/s over its 31 m): the
row env (``task="row"``, ``features``) and the field env (``CropRow-Field-Features-v1``:
``task="field"``, ``field_features``). The issue's bounds: the field env at >= 0.8x the
row env's step rate, a reset <= 50 ms.

    python benchmarks/perf/bench_field.py --steps 1800 --resets 10 --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import crowrow_env  # noqa: F401

CENTRED = {"start": {"y": 0.0, "theta": 0.0, "jitter_y": 0.0, "jitter_theta": 0.0}}
IDS = {"row": ("crowrow_env:CropRow-Field-Features-v1",
               {"task": "row", "obs_type": "features"}),
       "field": ("crowrow_env:CropRow-Field-Features-v1", {})}


def measure(env_id: str, kwargs: dict, steps: int, resets: int) -> tuple[float, float]:
    """(steps per s, mean reset time in ms) of ``env_id`` with ``kwargs``."""
    env = gym.make(env_id, scenario_overrides=CENTRED, **kwargs)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset(seed=0)
    rate = steps / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for k in range(resets):
        env.reset(seed=k + 1)
    reset_ms = 1000 * (time.perf_counter() - t0) / resets
    env.close()
    return rate, reset_ms


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1800)
    p.add_argument("--resets", type=int, default=10)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    out: dict[str, list[tuple[float, float]]] = {k: [] for k in IDS}
    for _ in range(a.repeats):  # interleaved, so both see the same machine load
        for name, (env_id, kwargs) in IDS.items():
            out[name].append(measure(env_id, kwargs, a.steps, a.resets))
    med = {k: (statistics.median(r for r, _ in v), statistics.median(m for _, m in v))
           for k, v in out.items()}
    for name, (rate, ms) in med.items():
        print(f"{name:6s} {rate:8.0f} steps/s   reset {ms:6.1f} ms")
    print(f"field / row step rate: {med['field'][0] / med['row'][0]:.2f}")


if __name__ == "__main__":
    main()
