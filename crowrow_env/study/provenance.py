"""Where a leaderboard's numbers come from: run sets, checkpoints and the software.

* A learned entry is a run set (independent training runs): a resolved spec with a
  ``run_specs()`` classmethod expands to its runs' specs (``agents:PPOFeatures`` to
  ``agents:PPOFeatures[0]``, ...); any other spec is one run (``n_runs = 1``).
* A run's checkpoint is the resolved object's ``checkpoint`` or ``default_checkpoint``
  (or the path of a ``ckpt:PATH`` spec); its metadata JSON beside it names
  ``trained_on`` (scenario names), ``selection_seeds`` (the validation seeds that picked
  it), ``selection_rule``, ``config_hash`` and ``commit``. :func:`checkpoint_facts`
  reads them with the file's sha256; older metadata without ``trained_on`` gives the
  scenarios of its training config's ``env_variants``/``env_kwargs``.
* :func:`software` records the commit and the versions of Python, gymnasium, pybullet,
  stable-baselines3 and torch; :func:`digest` hashes any JSON-able value (the config,
  a scenario file) so that two runs' commit-independent inputs can be compared.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import platform
import subprocess
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from crowrow_env.study.evaluation import resolve

#: The packages whose versions every leaderboard JSON records.
PACKAGES = ("gymnasium", "pybullet", "stable-baselines3", "torch", "numpy", "rliable")
_ROOT = Path(__file__).resolve().parents[2]


def digest(value: Any) -> str:
    """sha256 (hex) of ``value`` as canonical JSON (sorted keys; tuples as lists)."""
    text = json.dumps(value, sort_keys=True, default=lambda o: list(o)
                      if isinstance(o, (tuple, set)) else str(o))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def file_sha256(path: str | Path) -> str | None:
    """sha256 (hex) of a file's bytes (None if it cannot be read)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def software() -> dict[str, Any]:
    """The commit (``git rev-parse HEAD`` of the source tree, None outside a checkout;
    ``dirty`` True with uncommitted changes) and the versions of Python and
    :data:`PACKAGES`."""
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(_ROOT), *args], capture_output=True,
                                 text=True, timeout=10, check=True)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip()

    versions = package_versions(PACKAGES)
    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {"commit": commit, "dirty": None if status is None else bool(status),
            "versions": versions}


def package_versions(packages: Iterable[str]) -> dict[str, str | None]:
    """The versions of Python and of ``packages`` (None for one not installed)."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for pkg in packages:
        try:
            versions[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            versions[pkg] = None
    return versions


def run_specs(spec: str) -> list[str]:
    """The specs of a policy entry's runs: ``run_specs()`` of the resolved object where
    it has one (a run set), else ``[spec]``."""
    if spec.startswith("ckpt:"):
        return [spec]
    obj = resolve(spec)
    fn = getattr(obj, "run_specs", None)
    if callable(fn):
        runs = [str(s) for s in fn()]
        if runs:
            return runs
    return [spec]


def checkpoint_path(spec: str) -> Path | None:
    """The checkpoint ``.zip`` a run spec evaluates (None for an analytic policy)."""
    if spec.startswith("ckpt:"):
        return Path(spec[len("ckpt:"):])
    try:
        obj = resolve(spec)
    except ValueError:
        return None
    for attr in ("checkpoint", "default_checkpoint"):
        path = getattr(obj, attr, None)
        if isinstance(path, (str, Path)):
            return Path(path)
    return None


def _trained_on(meta: Mapping[str, Any]) -> list[str] | None:
    if isinstance(meta.get("trained_on"), list):
        return [str(s) for s in meta["trained_on"]]
    cfg = meta.get("config") if isinstance(meta.get("config"), Mapping) else {}
    names = [v.get("scenario") for v in cfg.get("env_variants") or []
             if isinstance(v, Mapping) and v.get("scenario")]
    if not names and isinstance(cfg.get("env_kwargs"), Mapping):
        names = [cfg["env_kwargs"].get("scenario")] if cfg["env_kwargs"].get("scenario") \
            else []
    return [str(n) for n in names] or None


def checkpoint_facts(spec: str) -> dict[str, Any]:
    """``{spec, checkpoint, sha256, trained_on, selection_seeds, selection_rule,
    config_hash, commit}`` of one run (None values where the run has no checkpoint or
    its metadata does not say)."""
    facts: dict[str, Any] = {"spec": spec, "checkpoint": None, "sha256": None,
                             "trained_on": None, "selection_seeds": None,
                             "selection_rule": None, "config_hash": None, "commit": None}
    path = checkpoint_path(spec)
    if path is None:
        return facts
    try:
        shown = str(path.resolve().relative_to(_ROOT))
    except ValueError:
        shown = str(path)
    facts.update(checkpoint=shown, sha256=file_sha256(path))
    try:
        meta = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return facts
    if isinstance(meta, Mapping):
        facts["trained_on"] = _trained_on(meta)
        for key in ("selection_seeds", "selection_rule", "config_hash", "commit"):
            facts[key] = meta.get(key)
    return facts


def _seed_values(seeds: Any) -> Iterable[tuple[int, int]]:
    """``selection_seeds`` as inclusive ranges: a list of ints, of [lo, hi] pairs, or
    a mapping of such lists (per scenario)."""
    if isinstance(seeds, Mapping):
        for v in seeds.values():
            yield from _seed_values(v)
    elif isinstance(seeds, (list, tuple)):
        for s in seeds:
            if isinstance(s, int) and not isinstance(s, bool):
                yield s, s
            elif (isinstance(s, (list, tuple)) and len(s) == 2
                  and all(isinstance(v, int) for v in s)):
                yield int(s[0]), int(s[1])


def selection_overlap(facts: Mapping[str, Any],
                       blocks: Mapping[str, tuple[int, int]]) -> str | None:
    """A one-line reason if the run's ``selection_seeds`` touch a scenario's test block
    (``blocks``: ``{scenario: (lo, hi)}``), else None."""
    for lo, hi in _seed_values(facts.get("selection_seeds")):
        for name, (tlo, thi) in blocks.items():
            if lo <= thi and tlo <= hi:
                return (f"policy {facts['spec']!r}: its checkpoint {facts['checkpoint']} "
                        f"was selected on seeds {lo}-{hi}, inside scenario {name!r}'s "
                        f"test block {tlo}-{thi}; select on validation seeds")
    return None
