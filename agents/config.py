"""Agent configs: rl-zoo-style YAML files in ``configs/agents/``, validated on load.

A config is read by the one config loader (:mod:`crowrow_env.config`) into an
:class:`AgentConfig` record; its keys are the record's fields (``*`` required)::

    extends: base/features.yaml # optional: start from another agent config (a name in
                                # configs/agents/ or a path relative to this file) and
                                # give only the keys that differ
    name: ppo_features          # the run's name (default: the file's stem)
    algo*: ppo                  # ppo | a2c | sac | td3 (Stable-Baselines3) | tqc (sb3-contrib)
    policy*: MlpPolicy          # MlpPolicy | CnnPolicy | MultiInputPolicy
    n_timesteps*: 400000        # env steps of the WRAPPED env (decisions)
    n_envs: 1                   # parallel envs of the VecEnv, at most MAX_ENVS
    vec_env: dummy              # dummy (one process) | subproc (one process per env)
    env_id: CropRow-v0          # a crowrow_env id (crowrow_env.registration.ENV_IDS)
    env_kwargs: {...}           # CropRowEnv keywords; split is forced to "train"
    env_variants: [{...}, ...]  # optional: per-env keyword overrides, cycled over the
                                # n_envs (e.g. scenario paper on env 0, fast on env 1)
    train_wrappers: [...]       # optional: wrappers of the TRAINING envs only, directly on
                                # the raw env (e.g. FeatureGlitches, sensor faults); not
                                # part of the agent, never replayed by its predictor
    wrappers: [...]             # crowrow_env.wrappers.apply_wrappers specs, innermost first
    normalize: {...}            # optional: VecNormalize keywords (norm_obs, norm_reward, ...)
    hyperparams: {...}          # the algorithm's constructor keywords; a schedule is
                                # written "lin_<start>" (linear decay to 0), never code
    policy_kwargs: {...}        # net_arch, log_std_init, ...; activation_fn by name
                                # (tanh | relu | elu | leaky_relu)
    seeds: {train: [lo, hi], validation: [lo, hi]}   # half-open ranges of reset seeds
                                # (mapped into the scenario's train range by split=train),
                                # which must not overlap
    eval: {freq: 20000, n_episodes: 4, deterministic: true, env_kwargs: {...},
           env_variants: [{...}, ...]}
                                # EvalCallback every ``freq`` total steps, n_episodes per
                                # variant (its own env_variants, else the training ones)
                                # on the validation seeds; env_kwargs merged over
    checkpoint: {freq: 50000}   # CheckpointCallback every ``freq`` total steps
    trained_on: [paper, fast]   # optional: the training envs' scenario names, checked
                                # against env_kwargs/env_variants; written into every
                                # checkpoint's metadata (the others are held out)

``env_kwargs.reward_weights`` may be a mapping of
:class:`~crowrow_env.rewards.RewardWeights` fields (the env's reward, reweighted).

Every value is a plain YAML value: nothing is evaluated as Python. A wrong key, type or
value raises :class:`AgentConfigError` (the loader's :class:`~crowrow_env.config.ConfigError`)
naming the file and the key, before any env is built: the env keywords are checked against
``CropRowEnv``'s signature and choices, the hyperparameters against the algorithm's.
A new key is one field of :class:`AgentConfig` (with its type and default).
"""

from __future__ import annotations

import argparse
import inspect
import re
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from crowrow_env import config as loader
from crowrow_env.config import ConfigError
from crowrow_env.scenario import CONFIG_DIR as _SHIPPED

Algo = Literal["ppo", "a2c", "sac", "td3", "tqc"]
ALGOS: tuple[str, ...] = typing.get_args(Algo)
POLICIES = ("MlpPolicy", "CnnPolicy", "MultiInputPolicy")
VEC_ENVS = ("dummy", "subproc")
ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")
#: The most parallel envs of a run (each is an env with its own simulator).
MAX_ENVS = 64
#: Where the shipped agents' configs live (``configs/agents``, packaged with the scenarios).
CONFIG_DIR = _SHIPPED / "agents"
#: The agent configs' kind for :mod:`crowrow_env.config`.
KIND = loader.Kind("agent config", CONFIG_DIR, ranges={
    "n_timesteps": (1, 10**10, "steps"),
    "n_envs": (1, MAX_ENVS, "envs"),
    "eval.freq": (1, 10**10, "steps"),
    "eval.n_episodes": (1, 10_000, "episodes"),
    "checkpoint.freq": (1, 10**10, "steps"),
    "seeds.train": (0, 2**31 - 1, "seed"),
    "seeds.validation": (0, 2**31 - 1, "seed"),
})
#: SB3 constructor keywords a config may not set (the run sets them).
RESERVED = ("policy", "env", "policy_kwargs", "seed", "tensorboard_log", "verbose", "device",
            "_init_setup_model")

#: The one config error class, under the name agents code has always caught.
AgentConfigError = ConfigError


def algo_class(algo: str) -> type:
    """The SB3 class of ``algo`` (one of :data:`ALGOS`)."""
    import stable_baselines3 as sb3

    if algo not in ALGOS:
        raise AgentConfigError(f"algo: {algo!r} is not one of {list(ALGOS)}")
    if algo == "tqc":
        from sb3_contrib import TQC

        return TQC
    return {"ppo": sb3.PPO, "a2c": sb3.A2C, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


#: ``base`` with ``over`` merged in (nested mappings merged, other values replaced).
deep_merge = loader.merge


@dataclass(frozen=True)
class SeedRanges:
    """Half-open ranges [lo, hi) of reset seeds for training and validation, disjoint."""

    train: tuple[int, int] = (0, 99_000)
    validation: tuple[int, int] = (99_000, 99_010)

    def __post_init__(self) -> None:
        for key in ("train", "validation"):
            lo, hi = getattr(self, key)
            if not lo < hi:
                raise ValueError(f"{key}: must be [lo, hi] with 0 <= lo < hi, "
                                 f"got {list(getattr(self, key))}")
        tr, va = self.train, self.validation
        if tr[0] < va[1] and va[0] < tr[1]:
            raise ValueError(f"train {list(tr)} and validation {list(va)} overlap")


@dataclass(frozen=True)
class Eval:
    """The validation runs (SB3's ``EvalCallback``): every ``freq`` total steps,
    ``n_episodes`` per validation variant, ``env_kwargs`` merged over the training ones."""

    freq: int = 20_000
    n_episodes: int = 4
    deterministic: bool = True
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_variants: list[dict[str, Any]] | None = None

    def __post_init__(self) -> None:
        if self.env_variants is not None and not self.env_variants:
            raise ValueError("env_variants: must be a non-empty list of mappings, got []")


@dataclass(frozen=True)
class Checkpoint:
    """SB3's ``CheckpointCallback`` every ``freq`` total steps."""

    freq: int = 50_000


@dataclass(frozen=True)
class AgentConfig:
    """A validated agent config (see the module docstring); ``raw`` is the resolved
    mapping (``extends:`` merged in), written beside every checkpoint."""

    algo: Algo
    policy: Literal["MlpPolicy", "CnnPolicy", "MultiInputPolicy"]
    n_timesteps: int
    name: str = "agent"
    n_envs: int = 1
    vec_env: Literal["dummy", "subproc"] = "dummy"
    env_id: str = "CropRow-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_variants: list[dict[str, Any]] = field(default_factory=list)
    train_wrappers: list[Any] = field(default_factory=list)
    wrappers: list[Any] = field(default_factory=list)
    normalize: dict[str, Any] | None = None
    hyperparams: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    seeds: SeedRanges = field(default_factory=SeedRanges)
    eval: Eval = field(default_factory=Eval)
    checkpoint: Checkpoint = field(default_factory=Checkpoint)
    trained_on: tuple[str, ...] | None = None
    raw: dict[str, Any] = field(default_factory=dict, init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        _check(self)

    @property
    def train_seeds(self) -> tuple[int, int]:
        return self.seeds.train

    @property
    def validation_seeds(self) -> tuple[int, int]:
        return self.seeds.validation

    @property
    def checkpoint_freq(self) -> int:
        return self.checkpoint.freq

    def env_kwargs_for(self, rank: int, validation: bool = False) -> dict[str, Any]:
        """The env keywords of training env ``rank`` of the VecEnv (its variant merged
        in), or with ``validation`` of validation env ``rank``."""
        kw = dict(self.env_kwargs)
        variants = self.validation_variants if validation else self.env_variants
        if variants:
            kw = deep_merge(kw, variants[rank % len(variants)])
        if validation:
            kw = deep_merge(kw, self.eval.env_kwargs)
        kw["split"] = "train"  # training never sees a test seed
        return kw

    @property
    def validation_variants(self) -> list[dict[str, Any]]:
        """The validation envs' variants (``eval.env_variants``, else ``env_variants``)."""
        return list(self.eval.env_variants or self.env_variants)


# ------------------------------------------------------------------------- the checks
def _check(cfg: AgentConfig) -> None:
    """The checks across keys and against other code's signatures (the types and ranges
    were checked by the loader): name, env id and keywords, wrappers, normalize,
    hyperparameters and the activation."""
    from crowrow_env.registration import ENV_IDS
    from crowrow_env.wrappers import wrapper_specs

    if not re.fullmatch(r"[A-Za-z0-9_-]+", cfg.name):
        raise KIND.error("name", f"must be letters, digits, '_' or '-', got {cfg.name!r}")
    bare = cfg.env_id.split(":", 1)[1] if ":" in cfg.env_id else cfg.env_id
    if bare not in ENV_IDS:
        raise KIND.error("env_id", f"{cfg.env_id!r} is not one of {sorted(ENV_IDS)}")
    object.__setattr__(cfg, "env_id", bare)
    if cfg.env_kwargs.get("split", "train") != "train":
        raise KIND.error("env_kwargs.split", f"training uses split='train', got "
                                             f"{cfg.env_kwargs['split']!r}")
    loader.check_env_kwargs(cfg.env_kwargs, KIND, "env_kwargs")
    for i, variant in enumerate(cfg.env_variants):
        loader.check_env_kwargs(deep_merge(cfg.env_kwargs, variant), KIND, f"env_variants[{i}]")
    for i in range(max(1, len(cfg.validation_variants))):
        where = f"eval.env_variants[{i}]" if cfg.eval.env_variants else "eval.env_kwargs"
        loader.check_env_kwargs(cfg.env_kwargs_for(i, validation=True), KIND, where)
    for key in ("wrappers", "train_wrappers"):
        try:
            wrapper_specs(getattr(cfg, key))
        except (TypeError, ValueError) as exc:
            raise KIND.error(key, str(exc)) from exc
    if cfg.normalize is not None:
        _check_keywords(cfg.normalize, _vec_normalize_params(), "normalize", "VecNormalize")
    _check_hyperparams(cfg.algo, cfg.hyperparams)
    rw = cfg.env_kwargs.get("reward_weights")
    if rw is not None:
        from crowrow_env.rewards import RewardWeights

        try:
            RewardWeights(**rw)
        except (TypeError, ValueError) as exc:
            raise KIND.error("env_kwargs.reward_weights", str(exc)) from exc
    if cfg.trained_on is not None:
        names = sorted({str(cfg.env_kwargs_for(r).get("scenario", _default_scenario()))
                        for r in range(cfg.n_envs)})
        if sorted(set(cfg.trained_on)) != names:
            raise KIND.error("trained_on", f"{list(cfg.trained_on)!r} is not the training "
                                           f"envs' scenarios {names}")
    act = cfg.policy_kwargs.get("activation_fn")
    if act is not None and act not in ACTIVATIONS:
        raise KIND.error("policy_kwargs.activation_fn",
                         f"{act!r} is not one of {list(ACTIVATIONS)}")


def _default_scenario() -> Any:
    from crowrow_env.env import CropRowEnv

    return inspect.signature(CropRowEnv).parameters["scenario"].default


def _vec_normalize_params() -> dict[str, inspect.Parameter]:
    from stable_baselines3.common.vec_env import VecNormalize

    params = dict(inspect.signature(VecNormalize.__init__).parameters)
    for k in ("self", "venv", "training"):
        params.pop(k, None)
    return params


def _check_keywords(values: Mapping[str, Any], params: Mapping[str, inspect.Parameter],
                    key: str, owner: str) -> None:
    """Each of ``values`` a keyword of ``params`` with a value of its annotated type; a
    schedule keyword (a callable in its annotation) also takes ``"lin_<start>"``."""
    hints = {k: p.annotation for k, p in params.items()}
    for k, v in values.items():
        if k not in params:
            raise KIND.error(f"{key}.{k}", f"not a keyword of {owner} (or set elsewhere in "
                                           f"the config)")
        _check_value(hints[k], v, f"{key}.{k}")


def _is_callable(tp: Any) -> bool:
    return tp is Callable or typing.get_origin(tp) is Callable or \
        getattr(typing.get_origin(tp), "__name__", "") == "Callable"


def _check_value(tp: Any, value: Any, key: str) -> None:
    if isinstance(tp, str) or tp is inspect.Parameter.empty:
        return  # unannotated or a forward reference: taken as written
    members = typing.get_args(tp) if typing.get_origin(tp) in (typing.Union, type(int | str)) \
        else (tp,)
    if any(_is_callable(m) for m in members) and isinstance(value, str):
        if not re.fullmatch(r"lin_[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?", value):
            raise KIND.error(key, f"bad value {value!r}; allowed: a number or a linear "
                                  f"schedule 'lin_<start>' (e.g. 'lin_0.0003')")
        return
    problems = []
    for m in members:
        if _is_callable(m):
            continue
        if m is type(None):
            if value is None:
                return
            continue
        try:
            loader.convert(m, value, KIND, key)
            return
        except ConfigError as exc:
            problems.append(str(exc))
    if problems:
        raise ConfigError(problems[0] if len(problems) == 1 else
                          f"{KIND.name} key {key!r}: bad value {value!r}; allowed: {tp}")


def _check_hyperparams(algo: str, hyper: Mapping[str, Any]) -> None:
    params = {k: p for k, p in inspect.signature(algo_class(algo)).parameters.items()
              if k not in RESERVED}
    _check_keywords(hyper, params, "hyperparams", algo.upper())


# ------------------------------------------------------------------------- loading
def parse_config(raw: Mapping[str, Any], name: str = "agent") -> AgentConfig:
    """Validate a config mapping (see the module docstring)."""
    if not isinstance(raw, Mapping):
        raise AgentConfigError(f"an agent config must be a mapping, got {type(raw).__name__}")
    raw = loader.merge({}, loader.extend(raw, KIND))  # a deep copy
    cfg = loader.build(AgentConfig, loader.merge({"name": name}, raw), KIND)
    object.__setattr__(cfg, "raw", raw)
    return cfg


def load_config(path: str | Path) -> AgentConfig:
    """Load and validate ``path`` (a YAML file, or the name of one in :data:`CONFIG_DIR`),
    its ``extends:`` chain merged in."""
    p = Path(path)
    if not p.suffix and not p.exists():
        p = loader.resolve_path(str(path), KIND)
    raw = loader.load_file(p, KIND)  # extends: resolved relative to the file
    try:
        return parse_config(raw, name=p.stem)
    except ConfigError as exc:
        raise ConfigError(f"{KIND.name} file {p}: {exc}") from exc


def seed_argument(text: str) -> int:
    """``--seed``'s type: an integer in [0, 2**32 - 1] (numpy's and SB3's seed range)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"must be in [0, {2**32 - 1}], got {value}")
    return value


def positive_argument(text: str) -> int:
    """``--n-timesteps``' type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


__all__ = ["ACTIVATIONS", "ALGOS", "CONFIG_DIR", "KIND", "MAX_ENVS", "POLICIES", "VEC_ENVS",
           "AgentConfig", "AgentConfigError", "Checkpoint", "Eval", "SeedRanges", "algo_class",
           "deep_merge", "load_config", "parse_config"]
