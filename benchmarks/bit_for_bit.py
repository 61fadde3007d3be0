"""Compare two study output folders bit for bit, apart from timings and renamed keys.

Each folder holds the output of ``crowrow leaderboard --quick`` (``leaderboard.json``) or
of ``crowrow reproduce`` (``table1.json``), or both; every JSON file that the two folders
share is compared value by value (floats exactly, no tolerance). Keys that hold wall or
CPU times, and the run's own bookkeeping (workers, backend, provenance: the commit and
whether the tree was clean), are skipped; a key renamed
between the two runs is mapped by :data:`RENAMED`. Every difference is printed with its
key path, and the changed ``is_success`` outcomes are listed per episode.

    python benchmarks/bit_for_bit.py BEFORE_DIR AFTER_DIR

Exit status: 0 when the folders agree, 1 on any difference, 2 on bad input (a folder
that is missing or shares no JSON file with the other).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

#: Keys that hold timings or the run's bookkeeping: never compared.
SKIPPED = frozenset({"elapsed_s", "episode_cpu_s", "workers", "backend", "wall_s",
                     "cpu_s", "started", "finished", "commit", "hostname", "python",
                     "provenance", "resumed_episodes"})
#: Keys renamed between the runs: the before name -> the after name.
RENAMED: dict[str, str] = {}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def compare(a: Any, b: Any, path: str = "") -> list[str]:
    """Every difference between ``a`` (before) and ``b`` (after), as ``path: a != b``."""
    if isinstance(a, dict) and isinstance(b, dict):
        a = {RENAMED.get(k, k): v for k, v in a.items() if k not in SKIPPED}
        b = {k: v for k, v in b.items() if k not in SKIPPED}
        out = [f"{path}/{k}: only before" for k in a.keys() - b.keys()]
        out += [f"{path}/{k}: only after" for k in b.keys() - a.keys()]
        for k in sorted(a.keys() & b.keys(), key=str):
            out += compare(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items before, {len(b)} after"]
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out += compare(x, y, f"{path}[{i}]")
        return out
    return [] if _same(a, b) else [f"{path}: {a!r} != {b!r}"]


def outcome_changes(before: Any, after: Any, path: str = "") -> list[str]:
    """The episodes whose ``is_success`` differs: one line each, with its seed."""
    out: list[str] = []
    if isinstance(before, dict) and isinstance(after, dict):
        if "seed" in before and "metrics" in before and isinstance(before["metrics"], dict):
            sa = before["metrics"].get("is_success")
            sb = after.get("metrics", {}).get("is_success")
            if not _same(sa, sb):
                out.append(f"{path} seed {before['seed']}: is_success {sa!r} -> {sb!r}")
            return out
        for k in before.keys() & after.keys():
            out += outcome_changes(before[k], after[k], f"{path}/{k}")
    elif isinstance(before, list) and isinstance(after, list):
        for i, (x, y) in enumerate(zip(before, after)):
            out += outcome_changes(x, y, f"{path}[{i}]")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    args = ap.parse_args(argv)
    for d in (args.before, args.after):
        if not d.is_dir():
            print(f"bit_for_bit: {d} is not a folder", file=sys.stderr)
            return 2
    names = sorted({p.name for p in args.before.glob("*.json")}
                   & {p.name for p in args.after.glob("*.json")})
    if not names:
        print(f"bit_for_bit: {args.before} and {args.after} share no JSON file",
              file=sys.stderr)
        return 2
    bad = False
    for name in names:
        a = json.loads((args.before / name).read_text(encoding="utf-8"))
        b = json.loads((args.after / name).read_text(encoding="utf-8"))
        diffs = compare(a, b)
        changed = outcome_changes(a, b)
        print(f"{name}: {'equal' if not diffs else f'{len(diffs)} differences'}")
        for line in diffs[:200]:
            print("  " + line)
        for line in changed:
            print("  outcome changed: " + line)
        bad = bad or bool(diffs)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
