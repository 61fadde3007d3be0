"""Run sets: ``crowrow train CONFIG --runs N [--seed S]``.

N independent runs of one config, seeds S, S+1, ..., S+N-1, each a whole
:func:`agents.training.train` run in its folder ``runs/<name>/<seed>/`` (checkpoints
with their metadata, ``evaluations.npz``, TensorBoard logs, ``final.zip``,
``best/best_model.zip``). They run on the episode runner's backends
(:mod:`crowrow_env.study.runner`): a spawned process pool on this machine
(``--workers``, by default min(N, cores, 2)), or ``--backend ray [--address HOST:PORT]``,
one Ray task per run (:class:`~crowrow_env.study.ray_backend.RayBackend`, which Ray
retries on a lost worker). A run that fails is reported and does not stop the others.

When the runs end (or on Ctrl-C, which stops the running ones), the finished runs stay
as they are, and ``runs/<name>/summary.png`` plots validation return and success against
steps, one line per run with their IQM (``rliable``) across runs, and
``runs/<name>/summary.json`` lists each run's cost and validations. ``--resume`` skips
the finished runs and continues the others from their last checkpoints.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.config import AgentConfig, AgentConfigError, load_config

#: Runs at a time on this machine by default (at most).
DEFAULT_WORKERS = 2


class TrainSetupError(ValueError):
    """Bad ``crowrow train`` input, found before any env is built (exit 2)."""


def check_args(args: argparse.Namespace) -> AgentConfig:
    """The config of ``args`` after checking every input, or :class:`SystemExit` (2)
    with one line naming the problem, before any env is built."""
    import sys

    try:
        if args.seed is None or not 0 <= args.seed < 2**32:
            raise TrainSetupError(f"--seed must be in [0, {2**32 - 1}], got {args.seed}")
        if args.runs is not None and args.seed + args.runs > 2**32:
            raise TrainSetupError(f"--seed {args.seed} + --runs {args.runs}: the last seed "
                                  f"passes {2**32 - 1}")
        if args.runs is not None and args.runs < 1:
            raise TrainSetupError(f"--runs must be >= 1, got {args.runs}")
        if args.workers is not None and args.workers < 1:
            raise TrainSetupError(f"--workers must be >= 1, got {args.workers}")
        if args.n_timesteps is not None and args.n_timesteps < 1:
            raise TrainSetupError(f"--n-timesteps must be >= 1, got {args.n_timesteps}")
        if args.address is not None and args.backend != "ray":
            raise TrainSetupError("--address needs --backend ray")
        if args.backend == "ray" and args.runs is None:
            raise TrainSetupError("--backend ray needs --runs N")
        if args.out is not None and args.out.exists() and not args.out.is_dir():
            raise TrainSetupError(f"--out {args.out}: not a folder")
        cfg = load_config(args.config)
        if args.backend == "ray":
            from crowrow_env.study.ray_backend import import_ray

            import_ray()
    except (TrainSetupError, AgentConfigError) as exc:
        print(f"crowrow train: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    except Exception as exc:  # RayNotInstalledError, a scenario error in a config, ...
        print(f"crowrow train: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    return cfg


@dataclass(frozen=True)
class RunJob:
    """One run of a run set, as plain data (it pickles to any worker)."""

    config: str
    seed: int
    out: str
    n_timesteps: int | None = None
    resume: bool = False
    progress: bool = True


@dataclass
class RunOutcome:
    """What one run gave: its summary (:func:`run_summary`) or the error text, and
    what it cost (wall and this worker's CPU seconds)."""

    job: RunJob
    result: dict[str, Any] | None = None
    error: str | None = field(default=None, repr=False)
    wall_s: float = 0.0
    cpu_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.result is not None


def finished(out: Path) -> bool:
    """Whether the run in ``out`` ended: its ``final.zip`` exists and is not one saved
    by an interruption (metadata ``interrupted``)."""
    meta = out / "final.json"
    if not (out / "final.zip").is_file() or not meta.is_file():
        return False
    return not json.loads(meta.read_text(encoding="utf-8")).get("interrupted", False)


def run_job(job: RunJob) -> RunOutcome:
    """Train one run (:func:`agents.training.train`); an exception is returned in the
    outcome, not raised. A :func:`finished` run is not retrained under ``resume``."""
    from agents.training import train

    t0, c0 = time.perf_counter(), time.process_time()
    try:
        out = Path(job.out)
        if not (job.resume and finished(out)):
            train(job.config, seed=job.seed, n_timesteps=job.n_timesteps, out=out,
                  progress_bar=job.progress, resume=job.resume,
                  label=f"run seed {job.seed}: ", tty=False)
        res = run_summary(out)
    except Exception as exc:  # noqa: BLE001 - reported, the other runs go on
        return RunOutcome(job, None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}",
                          time.perf_counter() - t0, time.process_time() - c0)
    return RunOutcome(job, res, None, time.perf_counter() - t0, time.process_time() - c0)


def run_summary(out: Path) -> dict[str, Any]:
    """A finished run's record: seed, steps, wall and CPU seconds, decisions/s, its
    last validation and the selected one (from the metadata of ``final.zip`` and
    ``best/best_model.zip``)."""
    meta = json.loads((out / "final.json").read_text(encoding="utf-8"))
    best = out / "best" / "best_model.json"
    sel = json.loads(best.read_text(encoding="utf-8")) if best.is_file() else {}
    wall = float(meta.get("wall_s", 0.0))
    return {"seed": meta["seed"], "out": str(out), "timesteps": meta["timesteps"],
            "wall_s": wall, "cpu_s": meta.get("cpu_s"),
            "decisions_per_s": round(meta["timesteps"] / wall, 1) if wall > 0 else None,
            "commit": meta.get("commit"), "final_validation": meta.get("validation"),
            "selected_validation": sel.get("validation")}


def _backend(args: argparse.Namespace, n: int) -> Any:
    from crowrow_env.study.runner import LocalBackend

    if args.backend == "ray":
        from crowrow_env.study.ray_backend import RayBackend

        return RayBackend(address=args.address, max_retries=1)
    workers = args.workers or min(n, os.cpu_count() or 1, DEFAULT_WORKERS)
    return LocalBackend(workers)


def main(cfg: AgentConfig, args: argparse.Namespace) -> int:
    """Train the run set of ``args`` (already checked); 0 if every run finished, 1 if
    one failed, 130 on Ctrl-C and 143 on SIGTERM (the finished runs kept and plotted)."""
    import sys

    root = Path(args.out) if args.out is not None else Path("runs") / cfg.name
    seeds = range(args.seed, args.seed + args.runs)
    jobs = [RunJob(str(args.config), s, str(root / str(s)), args.n_timesteps, args.resume,
                   not args.no_progress) for s in seeds]
    backend = _backend(args, len(jobs))
    where = ("one Ray task each" if args.backend == "ray"
             else f"{min(backend.workers, len(jobs))} at a time")
    print(f"training {len(jobs)} run(s) of {cfg.name} (seeds {seeds.start}.."
          f"{seeds.stop - 1}), {where}, under {root}/", flush=True)
    outcomes: list[RunOutcome] = []
    status = 0
    try:
        for _, outcome in backend.imap_unordered(run_job, jobs):
            outcomes.append(outcome)
            s = outcome.job.seed
            if outcome.ok:
                r = outcome.result or {}
                v = r.get("selected_validation") or {}
                print(f"run seed {s} finished: {r['timesteps']} steps, {outcome.wall_s:.0f} s "
                      f"wall, {r.get('cpu_s')} CPU-s; selected validation success "
                      f"{v.get('success')}, return {v.get('return')}", flush=True)
            else:
                status = 1
                first = (outcome.error or "").splitlines()[:1]
                print(f"run seed {s} failed: {first[0] if first else ''}", flush=True)
    except KeyboardInterrupt:
        from crowrow_env.study import signals

        status = signals.exit_status()  # 128 + SIGINT or SIGTERM
        print(f"crowrow train: interrupted; {sum(o.ok for o in outcomes)} finished "
              f"run(s) kept under {root}/", file=sys.stderr)
    finally:
        close = getattr(backend, "close", None)
        if close is not None:
            close()
    files = write_summary(root, [o for o in outcomes if o.ok], name=cfg.name)
    if files:
        print("wrote " + ", ".join(str(f) for f in files))
    return status


def curves(root: Path) -> dict[int, dict[str, np.ndarray]]:
    """Each run's validation log under ``root`` (``<seed>/evaluations.npz``): per seed,
    ``timesteps``, ``return`` and ``success`` (means over the validation episodes)."""
    out: dict[int, dict[str, np.ndarray]] = {}
    for p in sorted(root.glob("*/evaluations.npz")):
        if not p.parent.name.isdigit():
            continue
        with np.load(p) as log:
            t = np.asarray(log["timesteps"])
            ret = np.asarray(log["results"], float).mean(axis=1)
            succ = (np.asarray(log["successes"], float).mean(axis=1) if "successes" in log
                    else np.full(len(t), np.nan))
        out[int(p.parent.name)] = {"timesteps": t, "return": ret, "success": succ}
    return dict(sorted(out.items()))


def iqm(values: np.ndarray) -> float:
    """The interquartile mean of ``values`` (rliable's ``aggregate_iqm``)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(np.asarray(values, float).reshape(-1, 1)))


def write_summary(root: Path, outcomes: list[RunOutcome] | None = None,
                  name: str | None = None) -> list[Path]:
    """``summary.png`` (validation return and success against steps: one line per
    finished run and their IQM at the steps every one reached) and ``summary.json``
    under ``root``; the files written (none without a finished run)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {s: c for s, c in curves(root).items() if finished(root / str(s))}
    if not runs:
        return []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    common = sorted(set.intersection(*(set(r["timesteps"].tolist()) for r in runs.values())))
    iqms: dict[str, list[float]] = {}
    for ax, key, label in ((axes[0], "return", "validation return (mean per episode)"),
                           (axes[1], "success", "validation success rate")):
        for seed, r in runs.items():
            ax.plot(r["timesteps"], r[key], lw=1, alpha=0.6, marker=".", label=f"seed {seed}")
        if common:
            vals = [iqm(np.array([r[key][list(r["timesteps"]).index(t)] for r in runs.values()]))
                    for t in common]
            iqms[key] = vals
            ax.plot(common, vals, color="k", lw=2.5, label=f"IQM over {len(runs)} runs")
        ax.set_xlabel("training steps (decisions)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[1].set_ylim(-0.05, 1.05)
    name = name or root.name
    fig.suptitle(f"{name}: validation during training, {len(runs)} run(s)")
    png = root / "summary.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    summary = {"name": name, "runs": [run_summary(root / str(s)) for s in runs],
               "iqm": {"timesteps": [int(t) for t in common],
                       **{k: [round(float(x), 4) for x in v] for k, v in iqms.items()}}}
    if outcomes:
        by_seed = {o.job.seed: o for o in outcomes}
        for r in summary["runs"]:
            o = by_seed.get(int(r["seed"]))
            if o is not None:
                r["worker_wall_s"], r["worker_cpu_s"] = round(o.wall_s, 1), round(o.cpu_s, 1)
    js = root / "summary.json"
    js.write_text(json.dumps(summary, indent=2), encoding="utf-8")
    return [png, js]
