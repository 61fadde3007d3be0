"""Stable-Baselines3 agents for crowrow (imports ``crowrow_env`` and ``baselines``).

* :mod:`agents.config`: the YAML agent configs of ``configs/agents/``, validated;
* :mod:`agents.training`: ``crowrow train CONFIG`` (SB3 with TensorBoard, a validation
  ``EvalCallback`` and checkpoints with their metadata);
* :mod:`agents.policy`: :class:`~agents.policy.LearnedPolicy`, a checkpoint run on the
  RAW env through the same harness as the baselines.

The shipped agents are policy specs like the baselines' (``crowrow evaluate
agents:PPOFeatures``): :class:`PPOFeatures`, :class:`SACFeatures` (line features) and
:class:`PPOPixels` (rgb images, a CNN), each a checkpoint in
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


class PPOPixels(LearnedPolicy):
    """PPO with a CNN (SB3's NatureCNN) on the rgb image, resized to 80x60 inside the
    predictor, at the camera rate (``configs/agents/ppo_pixels.yaml``). Built for the
    pixels track's 160x120 rgb env; it sees only the image."""

    default_checkpoint = CHECKPOINT_DIR / "ppo_pixels.zip"


__all__ = ["LearnedPolicy", "PPOFeatures", "SACFeatures", "PPOPixels", "CHECKPOINT_DIR"]
