"""The Stable-Baselines3 callbacks of ``crowrow train`` (:mod:`agents.training`).

* :class:`MetaWriter`: the metadata JSON (and ``VecNormalize`` statistics) beside a
  checkpoint: config and its hash, seed, commit, what it trained on, how it was selected;
* :class:`MetadataCheckpoint`: SB3's ``CheckpointCallback`` writing that metadata too;
* :class:`ValidationCallback`: SB3's ``EvalCallback`` on the validation seeds, restarted
  on the same fields at every evaluation, with a final evaluation at the end of training;
* :class:`Selection`: after every validation, keeps the checkpoint selected by
  :data:`SELECTION_RULE` in ``best/best_model.zip``;
* :class:`Progress`: a progress bar on a terminal (tqdm, refreshed at most every
  ``mininterval`` s), one line per ``every`` steps otherwise, with the measured rate.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

#: How ``best/best_model.zip`` is chosen among the validations of a run: the highest
#: validation success rate, then the highest mean validation return; the earliest on
#: a tie of both.
SELECTION_RULE = "best validation success, then return"


def config_hash(raw: dict[str, Any]) -> str:
    """The sha256 (hex) of a config mapping, as canonical JSON (sorted keys)."""
    text = json.dumps(raw, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class MetaWriter:
    """Writes a checkpoint's metadata: the fields of :meth:`meta` to ``<zip>.json``.

    Args:
        cfg: the run's :class:`~agents.config.AgentConfig`.
        raw: the config mapping as run (``n_timesteps`` the steps asked for).
        seed: the training seed; commit: :func:`agents.training.git_commit`'s value.
        selection_seeds: the validation reset seeds of every validation.
        trained_on: the scenario names of the training envs.
    """

    def __init__(self, cfg: Any, raw: dict[str, Any], seed: int, commit: str,
                 selection_seeds: list[int], trained_on: list[str],
                 wall0: float = 0.0, cpu0: float = 0.0) -> None:
        self.cfg, self.raw, self.seed, self.commit = cfg, raw, seed, commit
        self.selection_seeds, self.trained_on = selection_seeds, trained_on
        self.hash = config_hash(raw)
        # time already spent by an earlier, resumed part of the run (s)
        self.wall0, self.cpu0 = wall0, cpu0
        self.t0, self.c0 = time.perf_counter(), time.process_time()

    def elapsed(self) -> tuple[float, float]:
        """Wall and CPU seconds of the run so far (this process, plus a resumed part)."""
        return (self.wall0 + time.perf_counter() - self.t0,
                self.cpu0 + time.process_time() - self.c0)

    def meta(self, model: Any, validation: dict[str, Any] | None = None) -> dict[str, Any]:
        wall, cpu = self.elapsed()
        out = {"name": self.cfg.name, "algo": self.cfg.algo, "config": self.raw,
               "config_hash": self.hash, "seed": self.seed, "commit": self.commit,
               "trained_on": self.trained_on, "selection_rule": SELECTION_RULE,
               "selection_seeds": self.selection_seeds,
               "timesteps": int(model.num_timesteps),
               "n_timesteps": int(self.raw["n_timesteps"]),
               "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
               "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        if validation is not None:
            out["validation"] = validation
        return out

    def write(self, zip_path: Path, model: Any, validation: dict[str, Any] | None = None
              ) -> None:
        meta = self.meta(model, validation)
        if self.cfg.normalize is not None:
            vn = zip_path.with_suffix(".vecnormalize.pkl")
            model.get_vec_normalize_env().save(str(vn))
            meta["vecnormalize"] = vn.name
        zip_path.with_suffix(".json").write_text(json.dumps(meta, indent=2), encoding="utf-8")


class MetadataCheckpoint(CheckpointCallback):
    """SB3's ``CheckpointCallback`` that also writes the metadata JSON beside each."""

    def __init__(self, writer: MetaWriter, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.writer = writer

    def _on_step(self) -> bool:
        due = self.n_calls % self.save_freq == 0
        ok = super()._on_step()
        if due:
            self.writer.write(Path(self._checkpoint_path(extension="zip")), self.model)
        return ok


class ValidationCallback(EvalCallback):
    """``EvalCallback`` that restarts the validation seed cycle before each evaluation
    (every evaluation runs the same validation fields), and evaluates the final model
    at the end of training (``final_step``: the run's last step, where a periodic
    evaluation would still see the model before its last update)."""

    def __init__(self, *args: Any, final_step: int, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.final_step = int(final_step)

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            if self.num_timesteps >= self.final_step:
                return True  # the final evaluation (_on_training_end) covers it
            self.eval_env.env_method("restart")
        return super()._on_step()

    def _on_training_end(self) -> None:
        freq, self.eval_freq = self.eval_freq, 1  # due now
        self.final_step = self.num_timesteps + 1
        try:
            self._on_step()
        finally:
            self.eval_freq = freq

    def last(self) -> dict[str, Any] | None:
        """The last validation: its step, success rate and mean return."""
        if not self.evaluations_timesteps:
            return None
        succ = self.evaluations_successes[-1] if self.evaluations_successes else []
        return {"timesteps": int(self.evaluations_timesteps[-1]),
                "success": float(np.mean(succ)) if len(succ) else float("nan"),
                "return": float(np.mean(self.evaluations_results[-1])),
                "n_episodes": len(self.evaluations_results[-1])}

    def preload(self, path: Path, upto: int) -> None:
        """Take the evaluations of ``path`` (an ``evaluations.npz``) up to step
        ``upto``, to continue a resumed run's log."""
        if not path.is_file():
            return
        with np.load(path) as log:
            keep = [i for i, t in enumerate(log["timesteps"]) if t <= upto]
            self.evaluations_timesteps = [int(log["timesteps"][i]) for i in keep]
            self.evaluations_results = [list(log["results"][i]) for i in keep]
            self.evaluations_length = [list(log["ep_lengths"][i]) for i in keep]
            if "successes" in log:
                self.evaluations_successes = [list(log["successes"][i]) for i in keep]


class Selection(BaseCallback):
    """Run after each validation of its parent :class:`ValidationCallback`: saves the
    model to ``best_model.zip`` (with metadata) when it is the best so far by
    :data:`SELECTION_RULE`."""

    def __init__(self, writer: MetaWriter, path: Path,
                 best: tuple[float, float] | None = None) -> None:
        super().__init__()
        self.writer, self.path, self.best = writer, path, best

    def _on_step(self) -> bool:
        last = self.parent.last() if self.parent is not None else None
        if last is None:
            return True
        succ = last["success"] if np.isfinite(last["success"]) else 0.0
        score = (succ, last["return"])
        if self.best is None or score > self.best:
            self.best = score
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.model.save(str(self.path))
            self.writer.write(self.path, self.model, validation=last)
        return True


class Progress(BaseCallback):
    """Training progress with the measured rate (decisions/s since this process
    started learning): on a terminal a tqdm bar refreshed at most every
    ``mininterval`` s; otherwise (output redirected) one line per ``every`` steps,
    flushed, prefixed by ``label``."""

    def __init__(self, total: int, every: int, label: str = "",
                 tty: bool | None = None, mininterval: float = 1.0) -> None:
        super().__init__()
        self.total, self.every, self.label = int(total), max(1, int(every)), label
        self.tty = sys.stderr.isatty() if tty is None else tty
        self.mininterval = mininterval
        self.bar: Any = None
        self._next = self.every

    def _on_training_start(self) -> None:
        self.t0, self.start = time.perf_counter(), int(self.model.num_timesteps)
        self._next = (self.start // self.every + 1) * self.every
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, initial=self.start, unit="step",
                            mininterval=self.mininterval, desc=self.label or None)

    def _on_step(self) -> bool:
        n = int(self.model.num_timesteps)
        if self.bar is not None:
            self.bar.update(n - self.bar.n)
        elif n >= self._next:
            self._next = (n // self.every + 1) * self.every
            self._line(n)
        return True

    def _line(self, n: int) -> None:
        self.printed = n
        dt = time.perf_counter() - self.t0
        rate = (n - self.start) / dt if dt > 0 else float("nan")
        print(f"{self.label}{n}/{self.total} steps, {rate:.0f} decisions/s, {dt:.0f} s",
              flush=True)

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif getattr(self, "printed", None) != int(self.model.num_timesteps):
            self._line(int(self.model.num_timesteps))  # the last step, always
