"""The loaded record of every shipped scenario, agent config and leaderboard config, in a
canonical form (plain values; tuples kept), and the snapshot taken of them.

``python tests/config_snapshot.py`` rewrites ``tests/data/config_records.txt``; the
snapshot in the repository was written before the configs were moved onto
:mod:`crowrow_env.config`, and ``tests/task/test_config.py`` asserts that every record still
equals it, bit for bit (floats compared by ``repr``).
"""

from __future__ import annotations

import ast
import dataclasses
import pprint
from pathlib import Path
from typing import Any

SNAPSHOT = Path(__file__).resolve().parent / "data" / "config_records.txt"
#: The closed-loop harness's settings, by the names its config had when it copied them,
#: and where its config holds them now (HarnessConfig holds the scenario's records).
HARNESS = {"v_d": "scenario.v_d", "duration": "scenario.duration",
           "control_dt": "scenario.control_dt", "camera_hz": "scenario.rates.camera_hz",
           "lag": "lag", "noise_px": "scenario.noise.px", "noise_rad": "scenario.noise.rad",
           "noise_mode": "scenario.noise.mode", "start_pose": "start_pose",
           "wheel_radius": "robot.wheel_radius", "track": "robot.track",
           "wheel_speed_max": "robot.wheel_speed_limit"}
AGENT = ("name", "algo", "policy", "n_timesteps", "n_envs", "vec_env", "env_id",
         "env_kwargs", "env_variants", "wrappers", "train_wrappers", "normalize",
         "hyperparams", "policy_kwargs", "train_seeds", "validation_seeds", "eval",
         "checkpoint_freq", "raw", "validation_variants")


def plain(x: Any) -> Any:
    """``x`` as plain Python values: dataclasses and mappings as dicts, tuples kept."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict) or hasattr(x, "items"):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, tuple):
        return tuple(plain(v) for v in x)
    if isinstance(x, list):
        return [plain(v) for v in x]
    return x


def _get(obj: Any, path: str) -> Any:
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def records() -> dict[str, Any]:
    from agents.config import CONFIG_DIR, load_config
    from crowrow_env.scenario import available_scenarios, load_scenario
    from crowrow_env.study.harness import HarnessConfig
    from crowrow_env.study.leaderboard import load_config as load_leaderboard

    out: dict[str, Any] = {"scenarios": {}, "harness": {}, "agents": {}}
    for name in available_scenarios():
        out["scenarios"][name] = plain(load_scenario(name))
        h = HarnessConfig.from_scenario(name)
        out["harness"][name] = {k: plain(_get(h, path)) for k, path in HARNESS.items()}
    for path in sorted(CONFIG_DIR.glob("*.yaml")):
        cfg = load_config(path)
        rec = {k: plain(getattr(cfg, k)) for k in AGENT}
        rec["env_kwargs_for"] = [plain(cfg.env_kwargs_for(r, v)) for v in (False, True)
                                 for r in range(max(cfg.n_envs, 1))]
        out["agents"][path.stem] = rec
    lb = load_leaderboard()
    out["leaderboard"] = {k: plain(getattr(lb, k)) for k in
                          ("seeds", "miscalibrate", "tracks", "quick_seeds", "quick_duration",
                           "quick_scenarios")}
    return out


def canonical(x: Any) -> Any:
    """Floats as their repr, so that equality is bit for bit (and -0.0 != 0.0)."""
    if isinstance(x, float):
        return ("float", repr(x))
    if isinstance(x, dict):
        return {k: canonical(v) for k, v in x.items()}
    if isinstance(x, tuple):
        return ("tuple", *[canonical(v) for v in x])
    if isinstance(x, list):
        return [canonical(v) for v in x]
    return x


def snapshot() -> dict[str, Any]:
    return ast.literal_eval(SNAPSHOT.read_text(encoding="utf-8"))


if __name__ == "__main__":
    SNAPSHOT.write_text(pprint.pformat(canonical(records()), width=100, sort_dicts=True)
                        + "\n", encoding="utf-8")
    print(f"wrote {SNAPSHOT}")
