"""Gymnasium registration of ``CropRow-v0`` and its pre-configured variants.

``CropRow-v0`` takes every :class:`~crowrow_env.env.CropRowEnv` keyword; the variants
fix a scenario and an observation (override any keyword in ``gymnasium.make``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

ENTRY_POINT = "crowrow_env.env:CropRowEnv"

#: id -> default keyword arguments.
ENV_IDS: dict[str, dict[str, Any]] = {
    "CropRow-v0": {},
    "CropRowPaper-v0": {"scenario": "paper"},
    "CropRowPaperPerception-v0": {"scenario": "paper", "feature_source": "perception"},
    "CropRowCurved-v0": {"scenario": "curved"},
    "CropRowKinematic-v0": {"scenario": "nominal", "dynamics": "kinematic"},
    "CropRowRGB-v0": {"scenario": "nominal", "obs_type": "rgb", "image_size": (84, 84)},
}


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS` (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, kwargs=dict(kwargs),
                         max_episode_steps=None)
