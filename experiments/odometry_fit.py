"""The switcher's headland odometry against the simulator's truth (VALIDATION seeds only).

``baselines:RowSwitcher`` integrates the wheel odometry from the start of each drive out:
the heading is the wheels' (v_R - v_L) h / d times ``YAW_SCALE``, and the position is
integrated along it. This drives the switcher over the first rows of each field, records
every step of each drive out, turn and approach with the true pose, and prints the
lateral error of that odometry integrated from the true pose at the drive out's start,
at the end of the turn and at every step of the approach (rms and largest, m), and the
same for a model in which the body's yaw follows the wheels' with a first-order lag
(tyre slip), over a grid of (yaw scale, lag).

    python experiments/odometry_fit.py --seeds 99000 99003 99004 99007
"""

from __future__ import annotations

import argparse
import math

import gymnasium as gym
import numpy as np

import crowrow_env  # noqa: F401
from baselines.row_switch import YAW_SCALE, RowSwitcher

STATES = ["follow", "drive_out", "turn", "approach"]


def record(scenario: str, seed: int, source: str, rows: int) -> np.ndarray:
    """(state, odo_distance, odo_heading, x, y, theta) of every step until ``rows``."""
    env = gym.make("crowrow_env:CropRow-Field-Features-v1", scenario=scenario,
                   feature_source=source, scenario_overrides={"miscalibrate": "camera"})
    obs, info = env.reset(seed=seed)
    pol = RowSwitcher.from_env(env)
    out, start = [], True
    while True:
        action, _ = pol.predict(obs, None, np.array([start]), True)
        start = False
        obs, _, term, trunc, info = env.step(action)
        out.append([STATES.index(pol._states[0].state), float(obs[4]), float(obs[5]),
                    *info["pose"]])
        if term or trunc or info["rows_completed"] >= rows:
            break
    env.close()
    return np.array(out)


def errors(a: np.ndarray, scale: float, lag: float, dt: float = 0.01) -> list[float]:
    """Lateral errors (m) of the odometry over each headland passage of ``a``."""
    st, errs, i = a[:, 0], [], 1
    while i < len(a):
        if st[i] == 1 and st[i - 1] == 0:
            j = i
            while j < len(a) and st[j] != 0:
                j += 1
            ox, oy, oth = a[i - 1, 3:6]
            c, s = math.cos(-oth), math.sin(-oth)
            th = thb = y = 0.0
            for k in range(i, j):
                th += scale * a[k, 2]
                thb = thb + (th - thb) * -math.expm1(-dt / lag) if lag > 0 else th
                y += a[k, 1] * math.sin(thb)
                if st[k] == 3 or (k + 1 < len(a) and st[k] == 2 and st[k + 1] == 3):
                    errs.append(s * (a[k, 3] - ox) + c * (a[k, 4] - oy) - y)
            i = j
        i += 1
    return errs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="field")
    ap.add_argument("--seeds", type=int, nargs="+", default=[99_000, 99_003, 99_004, 99_007])
    ap.add_argument("--feature-source", default="geometry")
    ap.add_argument("--rows", type=int, default=4)
    a = ap.parse_args()
    if not all(99_000 <= s <= 99_999 for s in a.seeds):
        raise SystemExit("odometry_fit: --seeds must be validation seeds (99000-99999)")
    runs = [record(a.scenario, s, a.feature_source, a.rows) for s in a.seeds]

    def line(scale: float, lag: float) -> str:
        e = np.array([x for r in runs for x in errors(r, scale, lag)])
        return (f"yaw scale {scale:.2f}  lag {lag:.2f} s: rms {np.sqrt(np.mean(e ** 2)):.3f} m,"
                f" largest {np.abs(e).max():.3f} m ({len(e)} steps)")

    print("shipped (the wheels' heading):", line(YAW_SCALE["pybullet"], 0.0))
    for scale in (1.05, 1.10, 1.15):
        for lag in (0.2, 0.3, 0.4, 0.5):
            print("  ", line(scale, lag))


if __name__ == "__main__":
    main()
