"""Trace the analytic switcher's headland handovers on one field (VALIDATION seeds only).

``baselines:RowSwitcher`` leaves its ``approach`` state for ``follow`` once the camera
has seen, for ``handover`` frames, a row whose lateral offset (the nominal camera's
ground line) lies within ``consistent`` of where its odometry puts the planned row. This
prints every state change of one field, and at each handover the two offsets side by
side with the truth: the odometry's lateral of the planned row (``e_odo``, m, + when
the robot is left of it), the camera's (``e_seen``), their difference (what
``consistent`` bounds), and the true offset of the robot to the planned row and to its
nearest row. A neighbour lies one row spacing (0.75 m) from the planned row, so it is
admitted when the odometry is off by more than spacing - consistent.

    python experiments/field_handover.py --scenario field_gaps --seed 99000 \
        --feature-source perception --rows 3
"""

from __future__ import annotations

import argparse
import math

import gymnasium as gym
import numpy as np

import crowrow_env  # noqa: F401
from baselines.approach import ground_line
from baselines.row_switch import RowSwitcher


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="field_gaps")
    ap.add_argument("--seed", type=int, default=99_000)
    ap.add_argument("--feature-source", default="perception")
    ap.add_argument("--consistent", type=float, default=0.5)
    ap.add_argument("--rows", type=int, default=6, help="stop after this many rows")
    a = ap.parse_args()
    if not 99_000 <= a.seed <= 99_999:
        raise SystemExit("field_handover: --seed must be a validation seed (99000-99999)")
    env = gym.make("crowrow_env:CropRow-Field-Features-v1", scenario=a.scenario,
                   feature_source=a.feature_source,
                   scenario_overrides={"miscalibrate": "camera"})
    obs, info = env.reset(seed=a.seed)
    pol = RowSwitcher.from_env(env, consistent=a.consistent)
    offsets = env.unwrapped.field.row_offsets
    before, start = None, True
    while True:
        action, _ = pol.predict(obs, None, np.array([start]), True)
        start = False
        obs, _, term, trunc, info = env.step(action)
        m = pol._states[0]
        if before is not None and m.state != before:
            x, y, th = info["pose"]
            target = float(offsets[info["row"]])
            text = (f"t {info['t']:7.2f} s  {before} -> {m.state}  switch {m.k}  pose "
                    f"({x:6.2f}, {y:+.3f}, {th:+.3f})  target row {info['row']}  "
                    f"nearest row {int(np.argmin(np.abs(offsets - y)))}  off target "
                    f"{y - target:+.3f} m")
            if before == "approach":
                side, w = pol.plan[m.k - 1]
                e_odo = -(m.y - side * w)
                g = ground_line(float(obs[0]), float(obs[1]), float(obs[2]), pol.camera) \
                    if obs[3] >= 0.5 else None
                e_seen = -g[1] if g is not None else math.nan
                text += (f"  e_odo {e_odo:+.3f}  e_seen {e_seen:+.3f}  |diff| "
                         f"{abs(e_odo - e_seen):.3f} m")
            print(text, flush=True)
        before = m.state
        if term or trunc or info["rows_completed"] >= a.rows:
            print(f"end t {info['t']:.2f} s: failure {info['failure']}, rows "
                  f"{info['rows_completed']}, pose {tuple(round(v, 3) for v in info['pose'])}")
            break
    env.close()


if __name__ == "__main__":
    main()
