"""Stable-Baselines3 agents for crowrow (imports ``crowrow_env`` and ``baselines``).

* :mod:`agents.config`: the YAML agent configs of ``configs/agents/``, validated;
* :mod:`agents.training`: ``crowrow train CONFIG`` (SB3 with TensorBoard, a validation
  ``EvalCallback`` and checkpoints with their metadata);
* :mod:`agents.runs`: ``crowrow train CONFIG --runs N``, independent runs and their plot;
* :mod:`agents.policy`: :class:`~agents.policy.LearnedPolicy`, a checkpoint run on the
  RAW env through the same harness as the baselines;
* :mod:`agents.run_set`: :class:`~agents.run_set.RunSet` (a shipped agent as several
  runs: ``agents:PPOGeneralist`` is every run, ``agents:PPOGeneralist[2]`` run 2) and
  ``ckpt:PATH`` specs.

The shipped agents are policy specs like the baselines' (``crowrow evaluate
agents:PPOFeatures``): :class:`PPOGeneralist`, :class:`PPOFeatures`, :class:`SACFeatures`,
:class:`TQCFeatures` (line features) and :class:`PPOPixels` (rgb images, a CNN), each
re-trainable by ``crowrow train configs/agents/<name>.yaml``. A checkpoint is a pickle: load only
trusted ones.
"""

from agents.policy import CHECKPOINT_DIR, LearnedPolicy
from agents.run_set import RunSet


class PPOGeneralist(RunSet):
    """PPO on scaled line features at the camera rate, trained on `paper`, `nominal`,
    `curved` and `fast` (``configs/agents/ppo_generalist.yaml``); its runs are in
    ``agents/checkpoints/ppo_generalist/run<k>/``."""

    run_set = "ppo_generalist"


class PPOFeatures(RunSet):
    """PPO on scaled line features at the camera rate, trained on `paper` and `fast`
    (``configs/agents/ppo_features.yaml``)."""

    run_set = "ppo_features"


class SACFeatures(RunSet):
    """SAC on scaled line features at the camera rate (``configs/agents/sac_features.yaml``)."""

    run_set = "sac_features"


class TQCFeatures(RunSet):
    """TQC (sb3-contrib: SAC with truncated quantile critics) on scaled line features at
    the camera rate (``configs/agents/tqc_features.yaml``)."""

    run_set = "tqc_features"


class PPOPixels(RunSet):
    """PPO with a CNN (SB3's NatureCNN) on the rgb image, resized to 80x60 inside the
    predictor, at the camera rate (``configs/agents/ppo_pixels.yaml``: trained on
    ``nominal`` and ``paper``). Built for the pixels track's 160x120 rgb env; it sees
    only the image."""

    run_set = "ppo_pixels"


__all__ = ["LearnedPolicy", "RunSet", "PPOGeneralist", "PPOFeatures", "SACFeatures",
           "TQCFeatures", "PPOPixels", "CHECKPOINT_DIR"]
