"""``crowrow train CONFIG``: train a Stable-Baselines3 agent from a YAML config.

The run (``out``, by default ``runs/<name>/<seed>``) holds:

* ``tb/``: TensorBoard logs (``tensorboard --logdir OUT/tb``): SB3's rollout and train
  scalars, and ``eval/mean_reward``, ``eval/success_rate`` from the validations;
* ``evaluations.npz``: every validation (SB3's ``EvalCallback`` log), the last one of
  the final model;
* ``checkpoints/<name>_<steps>_steps.zip``: SB3 checkpoints (``CheckpointCallback``);
* ``best/best_model.zip``: the checkpoint selected on the validation seeds by
  :data:`~agents.callbacks.SELECTION_RULE`;
* ``final.zip``: the model at the end of training;
* beside every ``.zip`` a ``.json`` (:class:`~agents.callbacks.MetaWriter`: the config
  as run and its hash, the seed, the git commit, what it trained on, how it was
  selected, its validation, steps, wall and CPU seconds), and the ``VecNormalize``
  statistics (``.vecnormalize.pkl``) when the config normalises.

The validation and checkpoint frequencies scale with ``n_timesteps`` (the same shares
of the run); a final validation of the final model closes every run.

Seeds: every training env resets only on reset seeds drawn from the config's
``seeds.train`` range, and the validation env cycles through ``seeds.validation``;
both are disjoint; ``split="train"`` maps the first into the scenario's train block and
the validation env runs on its validation block (``split="validation"``), so training
never sees a dev or test field. A ``.zip`` is a pickle: load only your own or trusted
checkpoints.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from agents.config import AgentConfig, algo_class, load_config
from agents.run_set import ship  # re-exported: it was defined here

REPO = Path(__file__).resolve().parent.parent

__all__ = ["TrainResult", "git_commit", "main", "make_env", "run_dir", "ship", "train"]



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
    from crowrow_env.env import SPLITS
    from crowrow_env.rewards import RewardWeights
    from crowrow_env.wrappers import ResetSeeds, apply_wrappers

    kw = cfg.env_kwargs_for(rank, validation)
    if validation and "validation" in SPLITS:
        kw["split"] = "validation"  # the scenario's validation block
    if isinstance(kw.get("reward_weights"), dict):
        kw["reward_weights"] = RewardWeights(**kw["reward_weights"])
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
    """Where a run wrote its models, what it cost (s: wall clock, CPU of this process)
    and its validations (``validation``: the last one; ``selected``: the one of
    ``best/best_model.zip``, by :data:`~agents.callbacks.SELECTION_RULE`)."""

    out: Path
    final: Path
    best: Path | None
    wall_s: float
    timesteps: int
    cpu_s: float = 0.0
    validation: dict[str, Any] | None = None
    selected: dict[str, Any] | None = None


def scaled_freq(freq: int, steps: int, config_steps: int, n_envs: int) -> int:
    """An eval or checkpoint frequency (total steps) of a config of ``config_steps``,
    scaled to a run of ``steps``: the same share of the run, at least one VecEnv step."""
    if steps == config_steps:
        return max(n_envs, int(freq))
    return max(n_envs, int(round(freq * steps / config_steps)))


def trained_on(cfg: AgentConfig) -> list[str]:
    """The scenario names of the training envs (the variants', else ``env_kwargs``'),
    in the order of the VecEnv's envs, each once."""
    names = [str(cfg.env_kwargs_for(r).get("scenario", "nominal")) for r in range(cfg.n_envs)]
    return list(dict.fromkeys(names))


def selection_seeds(cfg: AgentConfig) -> list[int]:
    """The validation reset seeds every validation runs (the first ``n_episodes`` of
    ``seeds.validation``, on each validation variant)."""
    lo, hi = cfg.validation_seeds
    return list(range(lo, min(hi, lo + int(cfg.eval.n_episodes))))


def last_checkpoint(out: Path) -> tuple[Path, int] | None:
    """The run's latest ``checkpoints/<name>_<steps>_steps.zip`` and its steps."""
    found = []
    for p in (out / "checkpoints").glob("*_steps.zip"):
        try:
            found.append((int(p.stem.rsplit("_", 2)[-2]), p))
        except ValueError:
            continue
    if not found:
        return None
    steps, path = max(found)
    return path, steps


def train(cfg: AgentConfig | str | Path, seed: int = 0, n_timesteps: int | None = None,
          out: str | Path | None = None, progress_bar: bool = True,
          verbose: int = 0, resume: bool = False, label: str = "",
          tty: bool | None = None, callbacks: list[Any] | None = None) -> TrainResult:
    """Train ``cfg`` (a config or its path) with ``seed``; see the module docstring.
    ``resume``: continue from the run's last checkpoint (if any) up to the steps asked.
    ``callbacks``: more SB3 callbacks, called after the run's own (its checkpoints and
    validations) at every step; one returning False ends the run as its last step would.
    Progress (``progress_bar``): a tqdm bar on a terminal, else a line per 5% of the
    run (``label`` before it)."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.preprocessing import (
        is_image_space,
        is_image_space_channels_first,
    )
    from stable_baselines3.common.vec_env import VecNormalize, VecTransposeImage

    from agents.callbacks import (
        MetadataCheckpoint,
        MetaWriter,
        Progress,
        Selection,
        ValidationCallback,
    )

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
    out = Path(out) if out is not None else run_dir(cfg.name, seed)
    out.mkdir(parents=True, exist_ok=True)
    raw = {**cfg.raw, "n_timesteps": steps}
    (out / "config.yaml").write_text(yaml.safe_dump(raw, sort_keys=False), encoding="utf-8")
    commit = git_commit()
    previous = last_checkpoint(out) if resume else None
    wall0 = cpu0 = 0.0
    if previous is not None:
        old = json.loads(previous[0].with_suffix(".json").read_text(encoding="utf-8"))
        wall0, cpu0 = float(old.get("wall_s", 0.0)), float(old.get("cpu_s", 0.0))
    writer = MetaWriter(cfg, raw, seed, commit, selection_seeds(cfg), trained_on(cfg),
                        wall0, cpu0)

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
        if previous is not None:
            venv = VecNormalize.load(str(previous[0].with_suffix(".vecnormalize.pkl")), venv)
        else:
            venv = VecNormalize(venv, gamma=gamma, **cfg.normalize)
        eval_venv = VecNormalize(eval_venv, training=False, norm_reward=False,
                                 **{k: v for k, v in cfg.normalize.items()
                                    if k in ("norm_obs", "clip_obs", "epsilon")})
    space = venv.observation_space
    if is_image_space(space) and not is_image_space_channels_first(space):
        # SB3 would put channels first on the training env only; do it on both, so that
        # the EvalCallback's VecNormalize sync walks the same wrapper stacks
        venv, eval_venv = VecTransposeImage(venv), VecTransposeImage(eval_venv)

    per_call = max(1, cfg.n_envs)
    eval_freq = scaled_freq(ev.freq, steps, cfg.n_timesteps, per_call)
    ckpt_freq = scaled_freq(cfg.checkpoint_freq, steps, cfg.n_timesteps, per_call)
    best_path = out / "best" / "best_model.zip"
    best_score = None
    if previous is not None and best_path.with_suffix(".json").is_file():
        v = json.loads(best_path.with_suffix(".json").read_text(encoding="utf-8"))
        v = v.get("validation") or {}
        if "success" in v and "return" in v:
            best_score = (float(v["success"]), float(v["return"]))
    eval_cb = ValidationCallback(
        eval_venv, callback_after_eval=Selection(writer, best_path, best_score),
        n_eval_episodes=ev.n_episodes * n_variants,
        eval_freq=max(1, eval_freq // per_call), log_path=str(out),
        deterministic=ev.deterministic, verbose=verbose, final_step=steps)
    ckpt_cb = MetadataCheckpoint(writer, save_freq=max(1, ckpt_freq // per_call),
                                 save_path=str(out / "checkpoints"), name_prefix=cfg.name)
    run_callbacks = [ckpt_cb, eval_cb]
    if progress_bar:
        run_callbacks.append(Progress(steps, max(per_call, steps // 20), label, tty=tty))
    algo = algo_class(cfg.algo)
    if previous is not None:
        model = algo.load(str(previous[0]), env=venv, device="cpu",
                          tensorboard_log=str(out / "tb"), verbose=verbose)
        eval_cb.preload(out / "evaluations.npz", previous[1])
    else:
        model = algo(cfg.policy, venv, policy_kwargs=policy_kwargs(cfg) or None, seed=seed,
                     tensorboard_log=str(out / "tb"), verbose=verbose, device="cpu",
                     **_hyperparams(cfg))
    try:
        model.learn(total_timesteps=max(0, steps - int(model.num_timesteps)),
                    callback=CallbackList(run_callbacks + list(callbacks or [])),
                    tb_log_name=cfg.name,
                    reset_num_timesteps=previous is None)
        final = out / "final.zip"
        model.save(str(final))
        writer.write(final, model, validation=eval_cb.last())
    except KeyboardInterrupt as stop:  # Ctrl-C or SIGTERM: keep what was learnt
        raise interrupted(out, model, writer.write, (venv, eval_venv)) from stop
    finally:
        venv.close()
        eval_venv.close()
    wall, cpu = writer.elapsed()
    selected = None
    if best_path.with_suffix(".json").is_file():
        selected = json.loads(best_path.with_suffix(".json").read_text(
            encoding="utf-8")).get("validation")
    return TrainResult(out, final, best_path if best_path.exists() else None, wall,
                       int(model.num_timesteps), cpu, eval_cb.last(), selected)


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


def run_dir(name: str, seed: int, root: str | Path = "runs") -> Path:
    """A run's folder: ``runs/<config name>/<seed>/`` (relative to the current folder)."""
    return Path(root) / name / str(int(seed))


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``crowrow train`` arguments."""
    p.add_argument("config", help="a YAML config (configs/agents/<name>.yaml) or its name")
    p.add_argument("--seed", type=int, default=0,
                   help="the training seed; with --runs N, the first of S..S+N-1 (default 0)")
    p.add_argument("--runs", type=int, default=None,
                   help="train N independent runs (seeds S..S+N-1) and plot them")
    p.add_argument("--workers", type=int, default=None,
                   help="runs at a time on this machine (default min(N, cores, 2))")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: a process pool; ray: one Ray task per run")
    p.add_argument("--address", default=None,
                   help="with --backend ray: a running cluster to join (default: start "
                        "a local Ray)")
    p.add_argument("--n-timesteps", type=int, default=None,
                   help="override the config's n_timesteps (eval and checkpoint "
                        "frequencies scale with it)")
    p.add_argument("--out", type=Path, default=None,
                   help="the run folder (default runs/<name>/<seed>/); with --runs, the "
                        "folder of the runs (default runs/<name>/)")
    p.add_argument("--resume", action="store_true",
                   help="continue each run from its last checkpoint; skip finished runs")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    p.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (0, 1, 2)")


def main(args: argparse.Namespace) -> int:
    """Run ``crowrow train`` for parsed ``args``: check every input (one line and exit
    2 before any env is built), then one run or, with ``--runs``, a run set
    (:mod:`agents.runs`)."""
    from agents import runs

    cfg = runs.check_args(args)
    if args.runs is not None:
        return runs.main(cfg, args)
    if args.resume and runs.finished(_out(cfg, args)):
        print(f"run {_out(cfg, args)} is finished (final.zip); nothing to resume")
        return 0
    res = train(cfg, seed=args.seed, n_timesteps=args.n_timesteps, out=_out(cfg, args),
                progress_bar=not args.no_progress, verbose=args.verbose, resume=args.resume)
    print(f"trained {res.timesteps} steps in {res.wall_s:.0f} s ({res.cpu_s:.0f} CPU-s); "
          f"final model {res.final}" + (f", selected on validation {res.best}"
                                         if res.best else ""))
    return 0


def _out(cfg: AgentConfig, args: argparse.Namespace) -> Path:
    return args.out if args.out is not None else run_dir(cfg.name, args.seed)
