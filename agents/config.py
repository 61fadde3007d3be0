"""Agent configs: rl-zoo-style YAML files in ``configs/agents/``, validated on load.

A config is a mapping with these keys (``*`` required)::

    name: ppo_features          # the run's name (default: the file's stem)
    algo*: ppo                  # ppo | a2c | sac | td3 (Stable-Baselines3) | tqc (sb3-contrib)
    policy*: MlpPolicy          # MlpPolicy | CnnPolicy | MultiInputPolicy
    n_timesteps*: 400000        # env steps of the WRAPPED env (decisions)
    n_envs: 1                   # parallel envs of the VecEnv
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
value raises :class:`AgentConfigError` naming the key.
"""

from __future__ import annotations

import copy
import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from crowrow_env.scenario import CONFIG_DIR as _SHIPPED

ALGOS = ("ppo", "a2c", "sac", "td3", "tqc")
POLICIES = ("MlpPolicy", "CnnPolicy", "MultiInputPolicy")
VEC_ENVS = ("dummy", "subproc")
ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")
KEYS = ("name", "algo", "policy", "n_timesteps", "n_envs", "vec_env", "env_id", "env_kwargs",
        "env_variants", "train_wrappers", "wrappers", "normalize", "hyperparams",
        "policy_kwargs", "seeds", "eval", "checkpoint", "trained_on")
REQUIRED = ("algo", "policy", "n_timesteps")
EVAL_KEYS = ("freq", "n_episodes", "deterministic", "env_kwargs", "env_variants")
#: Where the shipped agents' configs live (``configs/agents``, packaged with the scenarios).
CONFIG_DIR = _SHIPPED / "agents"


class AgentConfigError(ValueError):
    """An agent config is invalid; the message names the key."""


def algo_class(algo: str) -> type:
    """The SB3 class of ``algo`` (one of :data:`ALGOS`)."""
    import stable_baselines3 as sb3

    if algo not in ALGOS:
        raise AgentConfigError(f"algo: {algo!r} is not one of {list(ALGOS)}")
    if algo == "tqc":
        from sb3_contrib import TQC

        return TQC
    return {"ppo": sb3.PPO, "a2c": sb3.A2C, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


def _int(cfg: Mapping[str, Any], key: str, lo: int, where: str = "") -> int:
    v = cfg[key]
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise AgentConfigError(f"{where}{key}: must be an integer >= {lo}, got {v!r}")
    return v


def _mapping(cfg: Mapping[str, Any], key: str, where: str = "") -> dict[str, Any]:
    v = cfg.get(key) or {}
    if not isinstance(v, Mapping):
        raise AgentConfigError(f"{where}{key}: must be a mapping, got {v!r}")
    return dict(v)


def _range(v: Any, key: str) -> tuple[int, int]:
    if (not isinstance(v, (list, tuple)) or len(v) != 2
            or not all(isinstance(x, int) and not isinstance(x, bool) for x in v)
            or not 0 <= v[0] < v[1]):
        raise AgentConfigError(f"seeds.{key}: must be [lo, hi] with 0 <= lo < hi, got {v!r}")
    return int(v[0]), int(v[1])


def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``over`` merged in (nested mappings merged, other values replaced)."""
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


@dataclass
class AgentConfig:
    """A validated agent config (see the module docstring); ``raw`` is the mapping."""

    name: str
    algo: str
    policy: str
    n_timesteps: int
    n_envs: int = 1
    vec_env: str = "dummy"
    env_id: str = "CropRow-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_variants: list[dict[str, Any]] = field(default_factory=list)
    wrappers: list[Any] = field(default_factory=list)
    train_wrappers: list[Any] = field(default_factory=list)
    normalize: dict[str, Any] | None = None
    hyperparams: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    train_seeds: tuple[int, int] = (0, 99_000)
    validation_seeds: tuple[int, int] = (99_000, 99_010)
    eval: dict[str, Any] = field(default_factory=dict)
    checkpoint_freq: int = 50_000
    raw: dict[str, Any] = field(default_factory=dict)

    def env_kwargs_for(self, rank: int, validation: bool = False) -> dict[str, Any]:
        """The env keywords of training env ``rank`` of the VecEnv (its variant merged
        in), or with ``validation`` of validation env ``rank``."""
        kw = dict(self.env_kwargs)
        variants = self.validation_variants if validation else self.env_variants
        if variants:
            kw = deep_merge(kw, variants[rank % len(variants)])
        if validation:
            kw = deep_merge(kw, self.eval["env_kwargs"])
        kw["split"] = "train"  # training never sees a test seed
        return kw

    @property
    def validation_variants(self) -> list[dict[str, Any]]:
        """The validation envs' variants (``eval.env_variants``, else ``env_variants``)."""
        return list(self.eval.get("env_variants") or self.env_variants)


def parse_config(raw: Mapping[str, Any], name: str = "agent") -> AgentConfig:
    """Validate a config mapping (see the module docstring)."""
    from crowrow_env.registration import ENV_IDS
    from crowrow_env.wrappers import wrapper_specs

    if not isinstance(raw, Mapping):
        raise AgentConfigError(f"an agent config must be a mapping, got {type(raw).__name__}")
    unknown = sorted(set(raw) - set(KEYS))
    if unknown:
        raise AgentConfigError(f"unknown key(s) {unknown}; allowed: {list(KEYS)}")
    for k in REQUIRED:
        if k not in raw:
            raise AgentConfigError(f"{k}: required")
    algo = raw["algo"]
    if algo not in ALGOS:
        raise AgentConfigError(f"algo: {algo!r} is not one of {list(ALGOS)}")
    if raw["policy"] not in POLICIES:
        raise AgentConfigError(f"policy: {raw['policy']!r} is not one of {list(POLICIES)}")
    cfg = {"n_envs": 1, "vec_env": "dummy", "env_id": "CropRow-v0", **raw}
    n_timesteps = _int(cfg, "n_timesteps", 1)
    n_envs = _int(cfg, "n_envs", 1)
    if cfg["vec_env"] not in VEC_ENVS:
        raise AgentConfigError(f"vec_env: {cfg['vec_env']!r} is not one of {list(VEC_ENVS)}")
    env_id = cfg["env_id"]
    bare = env_id.split(":", 1)[1] if isinstance(env_id, str) and ":" in env_id else env_id
    if bare not in ENV_IDS:
        raise AgentConfigError(f"env_id: {env_id!r} is not one of {sorted(ENV_IDS)}")
    env_kwargs = _mapping(cfg, "env_kwargs")
    if env_kwargs.get("split", "train") != "train":
        raise AgentConfigError(f"env_kwargs.split: training uses split='train', "
                               f"got {env_kwargs['split']!r}")
    variants = cfg.get("env_variants") or []
    if not isinstance(variants, list) or not all(isinstance(v, Mapping) for v in variants):
        raise AgentConfigError(f"env_variants: must be a list of mappings, got {variants!r}")
    try:
        wrappers = list(cfg.get("wrappers") or [])
        wrapper_specs(wrappers)
    except (TypeError, ValueError) as exc:
        raise AgentConfigError(f"wrappers: {exc}") from exc
    try:
        train_wrappers = list(cfg.get("train_wrappers") or [])
        wrapper_specs(train_wrappers)
    except (TypeError, ValueError) as exc:
        raise AgentConfigError(f"train_wrappers: {exc}") from exc
    normalize = cfg.get("normalize")
    if normalize is not None and not isinstance(normalize, Mapping):
        raise AgentConfigError(f"normalize: must be a mapping or absent, got {normalize!r}")
    hyper = _mapping(cfg, "hyperparams")
    params = inspect.signature(algo_class(algo).__init__).parameters
    reserved = {"policy", "env", "policy_kwargs", "seed", "tensorboard_log", "verbose",
                "device", "_init_setup_model"}
    for k in hyper:
        if k not in params or k in reserved:
            raise AgentConfigError(f"hyperparams.{k}: not a keyword of {algo.upper()} "
                                   f"(or set elsewhere in the config)")
    pkw = _mapping(cfg, "policy_kwargs")
    act = pkw.get("activation_fn")
    if act is not None and act not in ACTIVATIONS:
        raise AgentConfigError(f"policy_kwargs.activation_fn: {act!r} is not one of "
                               f"{list(ACTIVATIONS)}")
    seeds = _mapping(cfg, "seeds")
    bad = sorted(set(seeds) - {"train", "validation"})
    if bad:
        raise AgentConfigError(f"seeds: unknown key(s) {bad}; allowed: ['train', 'validation']")
    tr = _range(seeds.get("train", [0, 99_000]), "train")
    va = _range(seeds.get("validation", [99_000, 99_010]), "validation")
    if tr[0] < va[1] and va[0] < tr[1]:
        raise AgentConfigError(f"seeds: train {list(tr)} and validation {list(va)} overlap")
    ev = _mapping(cfg, "eval")
    bad = sorted(set(ev) - set(EVAL_KEYS))
    if bad:
        raise AgentConfigError(f"eval: unknown key(s) {bad}; allowed: {list(EVAL_KEYS)}")
    ev = {"freq": 20_000, "n_episodes": 4, "deterministic": True, "env_kwargs": {}, **ev}
    _int(ev, "freq", 1, "eval.")
    _int(ev, "n_episodes", 1, "eval.")
    if not isinstance(ev["env_kwargs"], Mapping):
        raise AgentConfigError(f"eval.env_kwargs: must be a mapping, got {ev['env_kwargs']!r}")
    ev_var = ev.get("env_variants")
    if ev_var is not None and (not isinstance(ev_var, list) or not ev_var
                               or not all(isinstance(v, Mapping) for v in ev_var)):
        raise AgentConfigError(f"eval.env_variants: must be a non-empty list of mappings, "
                               f"got {ev_var!r}")
    ck = _mapping(cfg, "checkpoint")
    bad = sorted(set(ck) - {"freq"})
    if bad:
        raise AgentConfigError(f"checkpoint: unknown key(s) {bad}; allowed: ['freq']")
    ck_freq = _int({"freq": 50_000, **ck}, "freq", 1, "checkpoint.")
    rw = env_kwargs.get("reward_weights")
    if rw is not None:
        from crowrow_env.rewards import RewardWeights

        try:
            RewardWeights(**rw)
        except (TypeError, ValueError) as exc:
            raise AgentConfigError(f"env_kwargs.reward_weights: {exc}") from exc
    if "trained_on" in cfg:
        names = [str(deep_merge(env_kwargs, variants[r % len(variants)] if variants else {})
                     .get("scenario", "nominal")) for r in range(n_envs)]
        if (not isinstance(cfg["trained_on"], list)
                or sorted(set(map(str, cfg["trained_on"]))) != sorted(set(names))):
            raise AgentConfigError(f"trained_on: {cfg['trained_on']!r} is not the training "
                                   f"envs' scenarios {sorted(set(names))}")
    run_name = cfg.get("name", name)
    if not isinstance(run_name, str) or not run_name.replace("_", "").replace("-", "").isalnum():
        raise AgentConfigError(f"name: must be letters, digits, '_' or '-', got {run_name!r}")
    return AgentConfig(
        name=run_name, algo=algo, policy=cfg["policy"], n_timesteps=n_timesteps,
        n_envs=n_envs, vec_env=cfg["vec_env"], env_id=bare, env_kwargs=env_kwargs,
        env_variants=[dict(v) for v in variants], wrappers=wrappers,
        train_wrappers=train_wrappers,
        normalize=dict(normalize) if normalize is not None else None, hyperparams=hyper,
        policy_kwargs=pkw, train_seeds=tr, validation_seeds=va, eval=ev,
        checkpoint_freq=ck_freq, raw=copy.deepcopy(dict(raw)))


def load_config(path: str | Path) -> AgentConfig:
    """Load and validate ``path`` (a YAML file, or the name of one in :data:`CONFIG_DIR`)."""
    p = Path(path)
    if not p.exists() and not p.suffix:
        p = CONFIG_DIR / f"{path}.yaml"
    if not p.is_file():
        raise AgentConfigError(f"agent config {str(path)!r}: no such file")
    try:
        raw = yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise AgentConfigError(f"agent config {str(p)!r}: not valid YAML: {exc}") from exc
    return parse_config(raw, name=p.stem)
