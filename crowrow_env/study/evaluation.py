"""The evaluation harness: any ``PolicyPredictor``, analytic or learned, on the same
scenarios, seeds and metrics.

Policies are named by spec strings resolved at run time (:mod:`crowrow_env.study.specs`:
``"package.module:Name"`` and the registered prefixed forms), so the harness knows no
policy by name. The spec names a class with ``from_env(handle, **kwargs)`` or a
``factory(handle, **kwargs)``; either gets the env's fair handle
(:class:`~crowrow_env.handle.PolicyHandle`: the NOMINAL camera, control period, v_d,
spaces, scenario name, nominal crop height and image size; never the env) and returns an
object with SB3's ``predict(obs, state, episode_start, deterministic)``. The policy is
built anew after every reset, because each episode draws its own miscalibrated nominal
camera; what ``predict`` returns is checked (:func:`~crowrow_env.study.specs.policy_action`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from crowrow_env.scenario import SEED_BLOCKS
from crowrow_env.study.metrics import episode_metrics
from crowrow_env.study.specs import make_policy, policy_action, resolve, resolve_policy
from crowrow_env.study.stats import Summary, summarise_metric
from crowrow_env.study.trace import TraceRecorder

__all__ = ["EpisodeResult", "aggregate", "evaluate", "make_policy", "mean_ci95", "resolve",
           "resolve_policy", "run_episode", "block_seeds"]

#: Two-sided 95% Student-t quantiles for 1..30 degrees of freedom.
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201,
        2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074,
        2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


@dataclass
class EpisodeResult:
    """One evaluated episode: its seed, metrics, trace and the run's end state."""

    seed: int
    metrics: dict[str, float]
    trace: dict[str, NDArray] = field(repr=False)
    terminated: bool = False
    steps: int = 0
    #: The sum of the env's rewards over the episode (what SB3's ``evaluate_policy``
    #: reports per episode).
    episode_return: float = 0.0


def run_episode(env: gym.Env, policy: str | Any, seed: int,
                policy_kwargs: dict[str, Any] | None = None,
                max_steps: int | None = None) -> EpisodeResult:
    """Reset ``env`` with ``seed``, build the policy, run to the end; metrics of the run."""
    obs, info = env.reset(seed=int(seed))
    pol = make_policy(policy, env, **(policy_kwargs or {}))
    name = policy if isinstance(policy, str) else type(pol).__name__
    recorder = TraceRecorder()
    shape = tuple(env.action_space.shape or ())
    start = np.array([True])
    terminated = truncated = False
    steps = 0
    total = 0.0
    while not (terminated or truncated):
        action = policy_action(pol.predict(obs, None, start, True), shape, name)
        start = np.array([False])
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        recorder.add(info["t"], info["pose"], info)
        steps += 1
        if max_steps is not None and steps >= max_steps:
            break
    trace = recorder.arrays()
    trace["is_success"] = np.array([float(info.get("is_success", False))])
    trace["terminated"] = np.array([float(terminated)])
    H = env.unwrapped.camera.H
    m = episode_metrics(trace, H, steady_from=0.5 * env.unwrapped.scenario.duration)
    m["terminated"] = float(terminated)
    m["duration"] = float(trace["t"][-1]) if len(trace.get("t", [])) else 0.0
    return EpisodeResult(int(seed), m, trace, bool(terminated), steps, total)


def evaluate(policy: str | Any, env_id: str = "crowrow_env:CropRow-v0",
             seeds: Iterable[int] = (0,), env_kwargs: dict[str, Any] | None = None,
             policy_kwargs: dict[str, Any] | None = None,
             progress: Callable[[], None] | None = None) -> list[EpisodeResult]:
    """Evaluate ``policy`` on ``env_id`` for each seed (one env, reset per seed)."""
    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        out = []
        for s in seeds:
            out.append(run_episode(env, policy, s, policy_kwargs))
            if progress is not None:
                progress()
        return out
    finally:
        env.close()


def block_seeds(scenario: Any, n: int, block: str) -> list[int]:
    """The first ``n`` seeds of one of the scenario's seed blocks (``"train"``,
    ``"validation"``, ``"dev"`` or ``"test"``, see
    :class:`~crowrow_env.scenario.Seeds`): ``crowrow reproduce``, the docs and the tests
    use ``dev``; the leaderboard's published results use ``test``."""
    if block not in SEED_BLOCKS:
        raise ValueError(f"seed block must be one of {list(SEED_BLOCKS)}, got {block!r}")
    lo, hi = getattr(scenario.seeds, block)
    if n > hi - lo + 1:
        raise ValueError(f"only {hi - lo + 1} {block} seeds in {scenario.name!r}, asked {n}")
    return list(range(lo, lo + n))


def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its two-sided 95% Student-t confidence interval
    (NaN half-width for fewer than 2 finite values)."""
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if a.size == 0:
        return float("nan"), float("nan")
    if a.size == 1:
        return float(a[0]), float("nan")
    df = a.size - 1
    t = _T95[df - 1] if df <= len(_T95) else 1.96
    return float(a.mean()), float(t * a.std(ddof=1) / math.sqrt(a.size))


def aggregate(results: Sequence[EpisodeResult]) -> dict[str, Summary]:
    """Per metric, its :class:`~crowrow_env.study.stats.Summary` over the episodes where
    it is finite (a phase metric is NaN in an episode that never reached the row): the
    mean with its 95% interval inside the metric's range
    (:func:`~crowrow_env.study.stats.summarise_metric`: Wilson for a rate)."""
    keys = results[0].metrics.keys() if results else []
    return {k: summarise_metric(k, [r.metrics[k] for r in results]) for k in keys}
