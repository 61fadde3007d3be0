"""Time to skill: CPU and wall seconds from the start of ``crowrow train ppo_features``
until a validation checkpoint first beats rIBVS on the paper track's validation fields.

    PYTHONPATH=$PWD python benchmarks/time_to_skill.py [--config ppo_features] [--seed 2]
        [--n-timesteps N] [--fields 4] [--workers 2] [--vec-env dummy|subproc] [--out DIR]

The run is ``agents.training.train`` on the config (``crowrow train``'s code, its own
validations and checkpoints included). At each of its validations (and at its end) the
model is saved as a checkpoint with its metadata and evaluated by the study's runner
(``run_jobs``: one episode per field, ``--workers`` processes) on the paper track of
``configs/leaderboard_paper.yaml`` (perception features on 640x480 images, PyBullet,
scenario ``paper``, the true camera miscalibrated), on the first ``--fields`` fields of
the scenario's VALIDATION block, beside the track's reference, rIBVS, on the same
fields (computed once, cached in ``DIR/reference.json``). A checkpoint beats the
reference when both hold:

* whole run (Table I's metrics): mean RMSE x_v and mean MAD omega below the
  reference's, with as many successes or more;
* steady second half: mean ``steady_rmse_x_v`` at most 1.5 times the reference's.

The first checkpoint that beats it ends the run; the time to skill is measured then.
Printed (and written to ``DIR/time_to_skill.json``): the time to skill in wall and CPU
seconds (CPU: this process and its children: the env workers of ``--vec-env subproc``
and the evaluation workers), the training rate in decisions/s and where the time went:
rollouts (env steps and policy), PPO updates, ``crowrow train``'s validations and the
paper-track checks.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

REPO = Path(__file__).resolve().parents[1]
LEADERBOARD = REPO / "configs" / "leaderboard_paper.yaml"
TRACK = "paper"
#: The steady-half RMSE x_v may be at most this multiple of the reference's.
STEADY_FACTOR = 1.5
_TICK = os.sysconf("SC_CLK_TCK")


def tree_cpu() -> float:
    """CPU seconds of this process, its live descendants (read from /proc) with the
    children each of them has reaped (a ``SubprocVecEnv``'s env workers are children of
    the forkserver, which reaps them), and its own children that have exited."""
    t = os.times()
    total = time.process_time() + t.children_user + t.children_system
    todo, seen = [os.getpid()], set()
    while todo:
        pid = todo.pop()
        try:
            kids = [int(k) for task in os.listdir(f"/proc/{pid}/task")
                    for k in open(f"/proc/{pid}/task/{task}/children").read().split()]
        except OSError:
            continue
        for k in kids:
            if k in seen:
                continue
            seen.add(k)
            todo.append(k)
            try:
                fields = open(f"/proc/{k}/stat").read().rsplit(")", 1)[1].split()
                # utime, stime, and cutime, cstime: its own and its reaped children's
                total += sum(int(f) for f in fields[11:15]) / _TICK
            except (OSError, IndexError, ValueError):
                pass
    return total


def paper_track(n_fields: int) -> tuple[dict[str, Any], list[int], str]:
    """The paper track's env keywords on its validation block, the first ``n_fields``
    validation seeds, and the track's reference spec."""
    from crowrow_env.scenario import load_scenario
    from crowrow_env.study.config import load_config as load_leaderboard
    from crowrow_env.study.evaluation import block_seeds
    from crowrow_env.study.runner import miscalibrate_override

    lb = load_leaderboard(LEADERBOARD)
    track = next(t for t in lb.tracks if t.name == TRACK)
    name = track.scenarios[0]
    overrides = miscalibrate_override(lb.miscalibrate)
    seeds = block_seeds(load_scenario(name, overrides or None), n_fields, "validation")
    kw = {**track.env, "scenario": name, "scenario_overrides": overrides or None,
          "split": "validation"}
    return json.loads(json.dumps(kw)), seeds, track.reference or track.policies[0]


def evaluate_on(spec: str, env_kwargs: dict[str, Any], seeds: list[int],
                workers: int) -> dict[str, Any]:
    """Mean RMSE x_v, MAD omega and steady-half RMSE x_v, and the successes, of ``spec``
    on ``seeds`` (the study's runner), with the episodes' wall and CPU seconds."""
    from crowrow_env.study.evaluation import mean_ci95
    from crowrow_env.study.runner import EpisodeJob, run_jobs

    t0 = time.perf_counter()
    out = run_jobs([EpisodeJob(spec, env_kwargs, s) for s in seeds], workers=workers,
                   progress=False)
    failed = [o.error.splitlines()[0] for o in out if not o.ok and o.error]
    if failed:
        raise RuntimeError(f"{spec}: {failed[0]}")
    m = [o.result.metrics for o in out if o.result is not None]
    summary: dict[str, Any] = {k: mean_ci95([float(r[k]) for r in m])[0]
                               for k in ("rmse_x_v", "mad_omega", "steady_rmse_x_v")}
    summary["successes"] = int(sum(bool(r["is_success"]) for r in m))
    summary["episode_cpu_s"] = round(sum(o.cpu_s for o in out), 1)
    summary["wall_s"] = round(time.perf_counter() - t0, 1)
    return summary


def beats(agent: dict[str, Any], ref: dict[str, Any]) -> tuple[bool, bool]:
    """(whole run, steady half): see the module docstring. NaN never beats."""
    whole = (agent["successes"] >= ref["successes"] and agent["rmse_x_v"] < ref["rmse_x_v"]
             and agent["mad_omega"] < ref["mad_omega"])
    steady = agent["steady_rmse_x_v"] <= STEADY_FACTOR * ref["steady_rmse_x_v"]
    return bool(whole), bool(steady)


def reference(out: Path, env_kwargs: dict[str, Any], seeds: list[int], spec: str,
              workers: int) -> dict[str, Any]:
    """The reference's figures, from ``out/reference.json`` when it was computed on the
    same spec, env keywords and seeds, else computed and cached there."""
    path = out / "reference.json"
    key = {"spec": spec, "env_kwargs": env_kwargs, "seeds": seeds}
    if path.is_file():
        cached = json.loads(path.read_text(encoding="utf-8"))
        if {k: cached.get(k) for k in key} == key:
            return {**cached["summary"], "cached": True}
    summary = evaluate_on(spec, env_kwargs, seeds, workers)
    path.write_text(json.dumps({**key, "summary": summary}, indent=2), encoding="utf-8")
    return summary


class SkillCheck(BaseCallback):
    """Times the run (rollouts, PPO updates, validations, checks) and, every
    ``check_every`` VecEnv steps (the run's validations) and at its end, saves the
    model as a checkpoint and checks it against the reference; stops the run at the
    first checkpoint that beats it."""

    def __init__(self, check: Any, writer: Any, folder: Path, check_every: int,
                 eval_every: int, t0: tuple[float, float]) -> None:
        super().__init__()
        self.check, self.writer, self.folder = check, writer, folder
        self.check_every, self.eval_every = check_every, eval_every
        self.t0 = t0
        self.spent = {k: [0.0, 0.0] for k in ("rollouts", "ppo_updates", "validations",
                                              "checks")}
        self.checks: list[dict[str, Any]] = []
        self.skill: dict[str, Any] | None = None
        self._last = self._now()
        self._rollout_end: tuple[float, float] | None = None

    @staticmethod
    def _now() -> tuple[float, float]:
        return time.perf_counter(), time.process_time()

    def _add(self, key: str, since: tuple[float, float]) -> tuple[float, float]:
        now = self._now()
        self.spent[key][0] += now[0] - since[0]
        self.spent[key][1] += now[1] - since[1]
        return now

    def _on_rollout_start(self) -> None:
        if self._rollout_end is not None:
            self._add("ppo_updates", self._rollout_end)
        self._last = self._now()

    def _on_rollout_end(self) -> None:
        self._rollout_end = self._add("rollouts", self._last)

    def _on_step(self) -> bool:
        validated = self.n_calls % self.eval_every == 0
        self._last = self._add("validations" if validated else "rollouts", self._last)
        if self.n_calls % self.check_every == 0:
            return self._check()
        return True

    def _on_training_end(self) -> None:
        if self.skill is None and (not self.checks
                                   or self.checks[-1]["timesteps"] < self.num_timesteps):
            self._check()

    def _check(self) -> bool:
        start = self._now()
        path = self.folder / f"check_{self.num_timesteps}_steps.zip"
        self.model.save(str(path))
        self.writer.write(path, self.model)
        res = self.check(f"ckpt:{path}")
        self._last = self._add("checks", start)
        wall = time.perf_counter() - self.t0[0]
        cpu = tree_cpu() - self.t0[1]
        # wall_s and cpu_s: from the start of the run (the check's own are check_*)
        row = {**{k: v for k, v in res.items() if k not in ("wall_s", "episode_cpu_s")},
               "check_wall_s": res.get("wall_s"),
               "check_episode_cpu_s": res.get("episode_cpu_s"),
               "timesteps": int(self.num_timesteps), "wall_s": round(wall, 1),
               "cpu_s": round(cpu, 1)}
        self.checks.append(row)
        print(f"check at {row['timesteps']} decisions ({wall:.0f} s, {cpu:.0f} CPU-s): "
              f"RMSE x_v {res['rmse_x_v']:.2f} px, MAD omega {res['mad_omega']:.4f} rad/s, "
              f"steady RMSE x_v {res['steady_rmse_x_v']:.2f} px, {res['successes']} "
              f"successes; beats whole run {res['whole']}, steady half {res['steady']}",
              flush=True)
        if res["whole"] and res["steady"]:
            self.skill = row
            return False
        return True


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]  # one line, exit 2
        print(f"time_to_skill: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = _Parser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="ppo_features")
    p.add_argument("--seed", type=int, default=2)
    p.add_argument("--n-timesteps", type=int, default=None)
    p.add_argument("--fields", type=int, default=4)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default=None)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    for flag, v, lo in (("--seed", a.seed, 0), ("--fields", a.fields, 1),
                        ("--workers", a.workers, 1), ("--n-timesteps", a.n_timesteps, 1)):
        if v is not None and v < lo:
            p.error(f"{flag} must be >= {lo}, got {v}")
    from agents.config import load_config
    from crowrow_env.config import ConfigError

    try:
        a.cfg = load_config(a.config)
    except ConfigError as exc:
        p.error(str(exc).splitlines()[0])
    if a.out is None:
        a.out = Path("runs") / "time_to_skill" / str(a.seed)
    if a.out.exists() and not a.out.is_dir():
        p.error(f"--out {a.out} is not a folder")
    return a


def with_vec_env(cfg: Any, vec_env: str | None) -> Any:
    """``cfg`` with ``vec_env`` (None: as it is), re-validated from its raw mapping, so
    that its hash records the change."""
    if vec_env is None or vec_env == cfg.vec_env:
        return cfg
    from agents.config import parse_config

    return parse_config({**cfg.raw, "vec_env": vec_env}, name=cfg.name)


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    from agents.callbacks import MetaWriter
    from agents.training import (
        git_commit,
        scaled_freq,
        selection_seeds,
        train,
        trained_on,
    )

    cfg = with_vec_env(a.cfg, a.vec_env)
    a.out.mkdir(parents=True, exist_ok=True)
    env_kwargs, seeds, ref_spec = paper_track(a.fields)
    t = time.perf_counter()
    ref = reference(a.out, env_kwargs, seeds, ref_spec, a.workers)
    print(f"{ref_spec} on {len(seeds)} validation fields {seeds[0]}..{seeds[-1]} of the "
          f"paper track ({'cached' if ref.get('cached') else f'{time.perf_counter() - t:.0f} s'}"
          f"): RMSE x_v {ref['rmse_x_v']:.2f} px, MAD omega {ref['mad_omega']:.4f} rad/s, "
          f"steady RMSE x_v {ref['steady_rmse_x_v']:.2f} px, {ref['successes']} successes",
          flush=True)

    def check(spec: str) -> dict[str, Any]:
        res = evaluate_on(spec, env_kwargs, seeds, a.workers)
        whole, steady = beats(res, ref)
        return {**res, "whole": whole, "steady": steady}

    steps = cfg.n_timesteps if a.n_timesteps is None else a.n_timesteps
    run = a.out / "run"
    if (run / "config.yaml").is_file():
        shutil.rmtree(run)  # this benchmark's own earlier run
    (run / "checks").mkdir(parents=True, exist_ok=True)
    eval_every = max(1, scaled_freq(cfg.eval.freq, steps, cfg.n_timesteps, cfg.n_envs)
                     // cfg.n_envs)
    writer = MetaWriter(cfg, {**cfg.raw, "n_timesteps": steps}, a.seed, git_commit(),
                        selection_seeds(cfg), trained_on(cfg))
    t0 = (time.perf_counter(), tree_cpu())
    cb = SkillCheck(check, writer, run / "checks", eval_every, eval_every, t0)
    res = train(cfg, seed=a.seed, n_timesteps=steps, out=run, progress_bar=False,
                callbacks=[cb])
    wall, cpu = time.perf_counter() - t0[0], tree_cpu() - t0[1]
    spent = {k: {"wall_s": round(v[0], 1), "cpu_s": round(v[1], 1)} for k, v in cb.spent.items()}
    train_wall = cb.spent["rollouts"][0] + cb.spent["ppo_updates"][0]
    report = {"config": cfg.name, "seed": a.seed, "vec_env": cfg.vec_env,
              "n_timesteps": steps, "fields": seeds, "reference": ref, "checks": cb.checks,
              "skill": cb.skill, "timesteps": res.timesteps, "wall_s": round(wall, 1),
              "cpu_s": round(cpu, 1), "spent": spent,
              "decisions_per_s_training": round(res.timesteps / max(train_wall, 1e-9), 1),
              "decisions_per_s_wall": round(res.timesteps / wall, 1)}
    (a.out / "time_to_skill.json").write_text(json.dumps(report, indent=2), encoding="utf-8")
    if cb.skill is not None:
        s = cb.skill
        print(f"time to skill: {s['wall_s']:.0f} s wall, {s['cpu_s']:.0f} CPU-s, at "
              f"{s['timesteps']} decisions")
    else:
        print(f"no checkpoint beat {ref_spec} in both senses within {res.timesteps} decisions")
    print(f"run: {res.timesteps} decisions in {wall:.0f} s wall, {cpu:.0f} CPU-s "
          f"(vec_env {cfg.vec_env}); training {report['decisions_per_s_training']:.0f} "
          f"decisions/s (rollouts and updates), {report['decisions_per_s_wall']:.0f} "
          f"decisions/s over the run's wall time")
    for k, v in spent.items():
        print(f"  {k}: {v['wall_s']:.0f} s wall, {v['cpu_s']:.0f} CPU-s (this process)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
