"""``crowrow train CONFIG``: train a Stable-Baselines3 agent from a YAML config.

The run (``out``, by default ``results/agents/<name>/seed<S>``) holds:

* ``tb/``: TensorBoard logs (``tensorboard --logdir OUT/tb``): SB3's rollout and train
  scalars, and ``eval/mean_reward``, ``eval/success_rate`` from the validation runs;
* ``checkpoints/<name>_<steps>_steps.zip``: SB3 checkpoints (``CheckpointCallback``);
* ``best/best_model.zip``: the best checkpoint on the validation seeds (``EvalCallback``),
  and ``evaluations.npz`` there, its log;
* ``final.zip``: the model at the end of training;
* beside every ``.zip`` a ``.json`` with the config, the seed, the git commit (with
  ``+dirty`` if tracked files were modified, "unknown" outside git), the timesteps and
  the wall time so far, and beside it the ``VecNormalize`` statistics
  (``.vecnormalize.pkl``) when the config normalises.

Seeds: every training env resets only on reset seeds drawn from the config's
``seeds.train`` range, and the validation env cycles through ``seeds.validation``;
both are disjoint, and ``split="train"`` maps them into the scenario's train range, so
training never sees a test field. A ``.zip`` is a pickle: load only your own or trusted
checkpoints.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from agents.config import (
    AgentConfig,
    algo_class,
    load_config,
    positive_argument,
    seed_argument,
)

REPO = Path(__file__).resolve().parent.parent


def git_commit() -> str:
    """The repository's HEAD commit, with ``+dirty`` when tracked files differ from it,
    or ``"unknown"`` outside git."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True,
                             text=True, timeout=10, check=True)
        head = out.stdout.strip()
        if not head:
            return "unknown"
        st = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                            cwd=REPO, capture_output=True, text=True, timeout=10, check=True)
        return head + ("+dirty" if st.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def make_env(cfg: AgentConfig, rank: int, seeds: range, order: str, rng_seed: int,
             validation: bool = False, monitor: bool = True) -> Any:
    """One env of the run: ``crowrow_env:<env_id>`` with (training or ``validation``)
    env ``rank``'s keywords (a training env with the config's ``train_wrappers``), reset
    only on ``seeds`` (:class:`~crowrow_env.wrappers.ResetSeeds`), the config's wrappers,
    and SB3's ``Monitor`` outermost."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    import crowrow_env  # noqa: F401  (registers the ids)
    from crowrow_env.wrappers import ResetSeeds, apply_wrappers

    kw = cfg.env_kwargs_for(rank, validation)
    env = gym.make(f"crowrow_env:{cfg.env_id}", **kw)
    if not validation:
        env = apply_wrappers(env, cfg.train_wrappers)
    env = ResetSeeds(env, seeds, order=order, rng_seed=rng_seed)
    env = apply_wrappers(env, cfg.wrappers)
    return Monitor(env, info_keywords=("is_success",)) if monitor else env


def _activation(name: str | None) -> Any:
    import torch.nn as nn

    return {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU,
            "leaky_relu": nn.LeakyReLU}[name] if name else None


def _hyperparams(cfg: AgentConfig) -> dict[str, Any]:
    """The constructor keywords: ``"lin_<x>"`` -> a linear schedule from x to 0, a list
    ``train_freq`` -> a tuple; the rest as written."""
    from stable_baselines3.common.utils import LinearSchedule

    out: dict[str, Any] = {}
    for k, v in cfg.hyperparams.items():
        if isinstance(v, str) and v.startswith("lin_"):
            try:
                v = LinearSchedule(float(v[4:]), 0.0, 1.0)
            except ValueError as exc:
                raise ValueError(f"hyperparams.{k}: bad schedule {v!r}") from exc
        elif k == "train_freq" and isinstance(v, list):
            v = tuple(v)
        out[k] = v
    return out


def policy_kwargs(cfg: AgentConfig) -> dict[str, Any]:
    """The policy keywords, with ``activation_fn`` resolved from its name."""
    pkw = dict(cfg.policy_kwargs)
    if "activation_fn" in pkw:
        pkw["activation_fn"] = _activation(pkw["activation_fn"])
    return pkw


def _vec(cfg: AgentConfig, fns: list[Any]) -> Any:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    return SubprocVecEnv(fns) if cfg.vec_env == "subproc" and len(fns) > 1 else DummyVecEnv(fns)


@dataclass
class TrainResult:
    """Where a run wrote its models, and how long it took (s, wall clock)."""

    out: Path
    final: Path
    best: Path | None
    wall_s: float
    timesteps: int


def train(cfg: AgentConfig | str | Path, seed: int = 0, n_timesteps: int | None = None,
          out: str | Path | None = None, progress_bar: bool = True,
          verbose: int = 0) -> TrainResult:
    """Train ``cfg`` (a config or its path) with ``seed``; see the module docstring."""
    import torch
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CallbackList,
        CheckpointCallback,
        EvalCallback,
    )
    from stable_baselines3.common.preprocessing import (
        is_image_space,
        is_image_space_channels_first,
    )
    from stable_baselines3.common.vec_env import VecNormalize, VecTransposeImage

    if not isinstance(cfg, AgentConfig):
        cfg = load_config(cfg)
    # one intra-op thread: the nets are small, and on a shared 2-core machine more
    # threads only spin against the envs
    torch.set_num_threads(1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    steps = cfg.n_timesteps if n_timesteps is None else int(n_timesteps)
    if steps < 1:
        raise ValueError(f"n_timesteps must be >= 1, got {n_timesteps!r}")
    out = Path(out) if out is not None else Path("results/agents") / cfg.name / f"seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg.raw, sort_keys=False), encoding="utf-8")
    commit = git_commit()
    t0 = time.perf_counter()

    tr = range(*cfg.train_seeds)
    va = range(*cfg.validation_seeds)
    venv = _vec(cfg, [lambda r=r: make_env(cfg, r, tr, "random", seed * 1000 + r)
                      for r in range(cfg.n_envs)])
    n_variants = max(1, len(cfg.validation_variants))
    ev = cfg.eval
    eval_venv = _vec(cfg, [lambda r=r: make_env(cfg, r, va, "cycle", 0, validation=True)
                           for r in range(n_variants)])
    if cfg.normalize is not None:
        gamma = cfg.hyperparams.get("gamma", 0.99)
        venv = VecNormalize(venv, gamma=gamma, **cfg.normalize)
        eval_venv = VecNormalize(eval_venv, training=False, norm_reward=False,
                                 **{k: v for k, v in cfg.normalize.items()
                                    if k in ("norm_obs", "clip_obs", "epsilon")})
    space = venv.observation_space
    if is_image_space(space) and not is_image_space_channels_first(space):
        # SB3 would put channels first on the training env only; do it on both, so that
        # the EvalCallback's VecNormalize sync walks the same wrapper stacks
        venv, eval_venv = VecTransposeImage(venv), VecTransposeImage(eval_venv)

    def write_meta(zip_path: Path, model: Any) -> None:
        meta = {"name": cfg.name, "algo": cfg.algo, "config": cfg.raw, "seed": seed,
                "commit": commit, "timesteps": int(model.num_timesteps),
                "wall_s": round(time.perf_counter() - t0, 1),
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        if cfg.normalize is not None:
            vn = zip_path.with_suffix(".vecnormalize.pkl")
            model.get_vec_normalize_env().save(str(vn))
            meta["vecnormalize"] = vn.name
        zip_path.with_suffix(".json").write_text(json.dumps(meta, indent=2), encoding="utf-8")

    class MetadataCheckpoint(CheckpointCallback):
        """SB3's ``CheckpointCallback`` that also writes the metadata JSON beside each."""

        def _on_step(self) -> bool:
            due = self.n_calls % self.save_freq == 0
            ok = super()._on_step()
            if due:
                write_meta(Path(self._checkpoint_path(extension="zip")), self.model)
            return ok

    class BestMetadata(BaseCallback):
        """Called by ``EvalCallback`` on a new best: the metadata beside best_model.zip."""

        def _on_step(self) -> bool:
            write_meta(out / "best" / "best_model.zip", self.model)
            return True

    class ValidationCallback(EvalCallback):
        """``EvalCallback`` that restarts the validation seed cycle before each
        evaluation, so every evaluation runs the same validation fields."""

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.env_method("restart")
            return super()._on_step()

    per_call = max(1, cfg.n_envs)
    eval_cb = ValidationCallback(
        eval_venv, callback_on_new_best=BestMetadata(),
        n_eval_episodes=ev.n_episodes * n_variants,
        eval_freq=max(1, ev.freq // per_call), log_path=str(out / "best"),
        best_model_save_path=str(out / "best"), deterministic=ev.deterministic,
        verbose=verbose)
    ckpt_cb = MetadataCheckpoint(save_freq=max(1, cfg.checkpoint_freq // per_call),
                                 save_path=str(out / "checkpoints"), name_prefix=cfg.name)
    algo = algo_class(cfg.algo)
    model = algo(cfg.policy, venv, policy_kwargs=policy_kwargs(cfg) or None, seed=seed,
                 tensorboard_log=str(out / "tb"), verbose=verbose, device="cpu",
                 **_hyperparams(cfg))
    try:
        model.learn(total_timesteps=steps, callback=CallbackList([ckpt_cb, eval_cb]),
                    progress_bar=progress_bar, tb_log_name=cfg.name)
        final = out / "final.zip"
        model.save(str(final))
        write_meta(final, model)
    except KeyboardInterrupt as stop:  # Ctrl-C or SIGTERM: keep what was learnt
        raise interrupted(out, model, write_meta, (venv, eval_venv)) from stop
    finally:
        venv.close()
        eval_venv.close()
    best = out / "best" / "best_model.zip"
    return TrainResult(out, final, best if best.exists() else None,
                       time.perf_counter() - t0, int(model.num_timesteps))


def interrupted(out: Path, model: Any, write_meta: Any, venvs: tuple[Any, ...]
                ) -> KeyboardInterrupt:
    """A run stopped by Ctrl-C or SIGTERM: ``final.zip`` (and its metadata, marked
    ``interrupted``) saved from the current model; the error's message names it and the
    last checkpoint written. The vec envs are closed first, quietly: their worker
    processes may have died with the same Ctrl-C."""
    import contextlib

    from crowrow_env.study.errors import StudyInterrupted

    for venv in venvs:
        with contextlib.suppress(Exception):
            venv.close()
    final = out / "final.zip"
    model.save(str(final))
    write_meta(final, model)
    meta = json.loads(final.with_suffix(".json").read_text(encoding="utf-8"))
    final.with_suffix(".json").write_text(json.dumps({**meta, "interrupted": True}, indent=2),
                                          encoding="utf-8")
    done = sorted((int(p.stem.rsplit("_", 2)[-2]), p) for p in
                  (out / "checkpoints").glob("*_steps.zip") if p.with_suffix(".json").is_file())
    last = f"the last checkpoint written is {done[-1][1]}" if done else "no checkpoint was written"
    return StudyInterrupted(f"interrupted at {int(model.num_timesteps)} steps; {last}; "
                            f"{final} saved from the current model", [final], [])


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``crowrow train`` arguments."""
    p.add_argument("config", help="a YAML config (configs/agents/<name>.yaml) or its name")
    p.add_argument("--seed", type=seed_argument, default=0, help="the training seed (default 0)")
    p.add_argument("--n-timesteps", type=positive_argument, default=None,
                   help="override the config's n_timesteps")
    p.add_argument("--out", type=Path, default=None,
                   help="the run folder (default results/agents/<name>/seed<S>)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (0, 1, 2)")


def main(args: argparse.Namespace) -> int:
    """Run ``crowrow train`` for parsed ``args``; prints where the models are."""
    res = train(args.config, seed=args.seed, n_timesteps=args.n_timesteps, out=args.out,
                progress_bar=not args.no_progress, verbose=args.verbose)
    print(f"trained {res.timesteps} steps in {res.wall_s:.0f} s; final model {res.final}"
          + (f", best on validation {res.best}" if res.best else ""))
    return 0


def ship(src: str | Path, name: str, dest: str | Path | None = None) -> Path:
    """Copy checkpoint ``src`` (its ``.zip``, ``.json`` and any ``VecNormalize``
    statistics) to ``dest/<name>.zip`` (default ``agents/checkpoints/``), the metadata
    pointing at the renamed statistics. Returns the new ``.zip``."""
    import shutil

    src = Path(src)
    dest = Path(dest) if dest is not None else REPO / "agents" / "checkpoints"
    if not src.is_file() or not src.with_suffix(".json").is_file():
        raise ValueError(f"checkpoint {src}: needs its .zip and .json")
    dest.mkdir(parents=True, exist_ok=True)
    meta = json.loads(src.with_suffix(".json").read_text(encoding="utf-8"))
    out = dest / f"{name}.zip"
    shutil.copyfile(src, out)
    if meta.get("vecnormalize"):
        vn = f"{name}.vecnormalize.pkl"
        shutil.copyfile(src.parent / meta["vecnormalize"], dest / vn)
        meta["vecnormalize"] = vn
    meta["shipped_from"] = f"{src.parent.name}/{src.name}"
    out.with_suffix(".json").write_text(json.dumps(meta, indent=2), encoding="utf-8")
    return out
