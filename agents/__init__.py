"""Stable-Baselines3 agents for crowrow (imports ``crowrow_env`` and ``baselines``).

* :mod:`agents.config`: the YAML agent configs of ``configs/agents/``, validated;
* :mod:`agents.training`: ``crowrow train CONFIG`` (SB3 with TensorBoard, a validation
  ``EvalCallback`` and checkpoints with their metadata);
* :mod:`agents.policy`: :class:`~agents.policy.LearnedPolicy`, a checkpoint run on the
  RAW env through the same harness as the baselines.

The shipped agents are policy specs like the baselines' (``crowrow evaluate
agents:PPOFeatures``): :class:`PPOFeatures` and :class:`SACFeatures`, each a checkpoint in
``agents/checkpoints/`` re-trainable by ``crowrow train configs/agents/<name>.yaml``.
A checkpoint is a pickle: load only trusted ones.
"""

from agents.policy import CHECKPOINT_DIR, LearnedPolicy


class PPOFeatures(LearnedPolicy):
    """PPO on scaled line features at the camera rate (``configs/agents/ppo_features.yaml``)."""

    default_checkpoint = CHECKPOINT_DIR / "ppo_features.zip"


class SACFeatures(LearnedPolicy):
    """SAC on scaled line features at the camera rate (``configs/agents/sac_features.yaml``)."""

    default_checkpoint = CHECKPOINT_DIR / "sac_features.zip"


__all__ = ["LearnedPolicy", "PPOFeatures", "SACFeatures", "CHECKPOINT_DIR"]
