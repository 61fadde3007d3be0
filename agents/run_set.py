"""Learned entries as run sets, and checkpoints named by path.

A shipped agent is a set of independent training runs, each a checkpoint in
``agents/checkpoints/<run_set>/run<k>/<run_set>.zip`` (its metadata ``.json`` and any
``VecNormalize`` statistics beside it), copied there by :func:`ship_runs`. A
:class:`RunSet` subclass names its folder (``run_set``); its spec means every run
(:meth:`RunSet.run_specs`, :attr:`RunSet.n_runs`), and ``Spec[k]`` is run k alone
(:meth:`RunSet.run`), a policy like any other. A subclass without a run set on disk
keeps its one ``default_checkpoint`` and counts as ``n_runs = 1``.

``ckpt:PATH/TO/final.zip`` names a checkpoint written by ``crowrow train``
(:func:`checkpoint_policy`): it is checked when the spec is resolved (a missing or
unreadable file, missing metadata) and against the env's keywords before any env is
built (:func:`check_fits`: a checkpoint trained on another observation or action type).
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any, ClassVar

from agents.policy import CHECKPOINT_DIR, LearnedPolicy, load_checkpoint

_RUN_DIR = re.compile(r"^run(\d+)$")


def run_paths(folder: Path) -> list[Path]:
    """The run checkpoints of a run-set folder, ``run<k>/*.zip``, in the order of k
    (k = 0, 1, ..., without gaps: a missing run is an error, not a silent renumbering)."""
    found: dict[int, Path] = {}
    if folder.is_dir():
        for d in folder.iterdir():
            m = _RUN_DIR.match(d.name)
            zips = sorted(d.glob("*.zip")) if m is not None and d.is_dir() else []
            if m is not None and zips:
                found[int(m.group(1))] = zips[0]
    if sorted(found) != list(range(len(found))):
        raise ValueError(f"run set {folder}: runs {sorted(found)} are not 0..{len(found) - 1}")
    return [found[k] for k in range(len(found))]


class RunSet(LearnedPolicy):
    """A :class:`~agents.policy.LearnedPolicy` shipped as several runs.

    Class attributes: ``run_set`` (the folder under ``agents/checkpoints/``),
    ``n_runs`` (the runs found there; 1 without a run set) and ``run_index`` (k for
    the class of one run, else None). ``from_env`` on the set's own class uses run 0
    (its ``default_checkpoint``); ``Spec[k]`` uses run k."""

    run_set: ClassVar[str | None] = None
    n_runs: ClassVar[int] = 1
    run_index: ClassVar[int | None] = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.run_index is None and cls.run_set is not None:
            paths = run_paths(CHECKPOINT_DIR / cls.run_set)
            if paths:
                cls.n_runs = len(paths)
                cls.default_checkpoint = paths[0]

    @classmethod
    def checkpoints(cls) -> list[Path]:
        """Every run's checkpoint (one: ``default_checkpoint``, without a run set)."""
        if cls.run_index is None and cls.run_set is not None:
            paths = run_paths(CHECKPOINT_DIR / cls.run_set)
            if paths:
                return paths
        return [cls.default_checkpoint] if cls.default_checkpoint is not None else []

    @classmethod
    def run_specs(cls) -> list[str]:
        """One spec per run: ``"module:Name[k]"`` (``"module:Name"`` for one run
        without a run set)."""
        base = f"{cls.__module__}:{cls.__qualname__}"
        if cls.run_index is not None or not cls._has_set():
            return [base]
        return [f"{base}[{k}]" for k in range(cls.n_runs)]

    @classmethod
    def _has_set(cls) -> bool:
        return cls.run_set is not None and bool(run_paths(CHECKPOINT_DIR / cls.run_set))

    @classmethod
    def run(cls, k: int) -> type[RunSet]:
        """The policy class of run ``k`` (0-based); ValueError naming the range."""
        paths = cls.checkpoints()
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < len(paths):
            raise ValueError(f"{cls.__qualname__}[{k}]: no such run; it has runs "
                             f"0..{len(paths) - 1}")
        return type(f"{cls.__name__}[{k}]", (cls,),
                    {"default_checkpoint": paths[k], "run_index": k, "n_runs": 1,
                     "__module__": cls.__module__,
                     "__qualname__": f"{cls.__qualname__}[{k}]",
                     "__doc__": f"Run {k} of {cls.__qualname__} ({paths[k].name})."})


#: The keywords of the env that decide a checkpoint's spaces, with CropRow-v0's defaults.
SPACE_KEYS: dict[str, Any] = {"obs_type": "features", "action_type": "omega",
                              "image_size": None}


def _space_kwargs(kw: dict[str, Any]) -> dict[str, Any]:
    out = {k: kw.get(k, d) for k, d in SPACE_KEYS.items()}
    size = out.pop("image_size")
    if out["obs_type"] != "features":  # features are in the true camera's pixels anyway
        size = size if size is not None else (160, 120)
        out["image_size"] = [int(v) for v in size]
    return out


def check_fits(path: str | Path, env_kwargs: dict[str, Any]) -> None:
    """ValueError (one line naming the checkpoint and the keyword) if checkpoint
    ``path`` was trained on an env whose observation or action space differs from that
    of ``CropRow-v0(**env_kwargs)`` (``obs_type``, ``action_type``, an image's size)."""
    _, meta, _ = load_checkpoint(path)
    trained = _space_kwargs(dict(meta.get("config", {}).get("env_kwargs") or {}))
    wanted = _space_kwargs(dict(env_kwargs or {}))
    for k in SPACE_KEYS:  # obs_type first: it decides the rest
        if trained.get(k) != wanted.get(k):
            raise ValueError(f"checkpoint {path}: trained with {k}={trained.get(k)!r}, "
                             f"this env has {k}={wanted.get(k)!r}: its observation or "
                             f"action space does not match")


def checkpoint_policy(path: str | Path) -> type[RunSet]:
    """The policy class of ``ckpt:PATH``: checkpoint ``path`` (loaded now, so that a
    bad path fails when the spec is resolved)."""
    p = Path(path)
    if p.suffix != ".zip":
        raise ValueError(f"ckpt:{path}: a checkpoint is a .zip written by crowrow train")
    load_checkpoint(p)
    return type(f"ckpt:{p}", (RunSet,), {"default_checkpoint": p, "run_index": 0,
                                          "n_runs": 1, "__module__": __name__,
                                          "check_fits": classmethod(
                                              lambda cls, kw: check_fits(p, kw))})


def ship_runs(root: str | Path, name: str, which: str = "best/best_model.zip",
              dest: str | Path | None = None) -> list[Path]:
    """Copy each run of ``root`` (``runs/<config>/<seed>/``, in seed order) into
    ``dest/<name>/run<k>/<name>.zip`` (default ``agents/checkpoints``), with its
    metadata (``shipped_from``: the run's seed and file) and statistics. ``which``: the
    checkpoint of each run, by default the one selected on validation."""
    root = Path(root)
    dest = Path(dest) if dest is not None else CHECKPOINT_DIR
    seeds = sorted(int(d.name) for d in root.iterdir() if d.name.isdigit()
                   and (d / which).is_file())
    if not seeds:
        raise ValueError(f"{root}: no run with {which}")
    out = []
    for k, seed in enumerate(seeds):
        src = root / str(seed) / which
        folder = dest / name / f"run{k}"
        folder.mkdir(parents=True, exist_ok=True)
        meta = json.loads(src.with_suffix(".json").read_text(encoding="utf-8"))
        shutil.copyfile(src, folder / f"{name}.zip")
        if meta.get("vecnormalize"):
            shutil.copyfile(src.parent / meta["vecnormalize"],
                            folder / f"{name}.vecnormalize.pkl")
            meta["vecnormalize"] = f"{name}.vecnormalize.pkl"
        meta["shipped_from"] = f"{root.name}/{seed}/{which}"
        (folder / f"{name}.json").write_text(json.dumps(meta, indent=2), encoding="utf-8")
        out.append(folder / f"{name}.zip")
    return out


def ship(src: str | Path, name: str, dest: str | Path | None = None) -> Path:
    """Copy checkpoint ``src`` (its ``.zip``, ``.json`` and any ``VecNormalize``
    statistics) to ``dest/<name>.zip`` (default ``agents/checkpoints/``), the metadata
    pointing at the renamed statistics. Returns the new ``.zip``."""
    src = Path(src)
    dest = Path(dest) if dest is not None else CHECKPOINT_DIR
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
