"""The table of a shipped run set, read from its runs' metadata (and, where committed,
the run set's ``summary.json`` of ``crowrow train --runs``), as docs/agents.md shows it.

    PYTHONPATH=$PWD python experiments/run_set_table.py ppo_features \
        [--summary docs/results/agents/ppo_features_runs.json]

One row per run: its seed, the steps trained, wall and CPU seconds of the whole run
(from the summary; else the metadata's, at the selected checkpoint), the step the
checkpoint was selected at, its validation success and return, and (from the summary)
the final checkpoint's validation. Exit 2 with one line for a run set that is not there.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from agents.policy import CHECKPOINT_DIR
from agents.run_set import run_paths


def _val(v: dict[str, Any] | None) -> str:
    if not v:
        return "—"
    n = int(v["n_episodes"])
    return f"{v['success']:.2f} ({round(v['success'] * n)}/{n}), {v['return']:,.0f}"


def table(name: str, summary: Path | None = None) -> str:
    """The markdown table of run set ``name`` (agents/checkpoints/<name>/run<k>/)."""
    paths = run_paths(CHECKPOINT_DIR / name)
    if not paths:
        raise ValueError(f"no run set agents/checkpoints/{name}/run<k>/")
    runs = {}
    if summary is not None:
        runs = {int(r["seed"]): r for r in json.loads(summary.read_text())["runs"]}
    rows = ["| run | seed | steps | wall (s) | CPU (s) | selected at | selected: validation "
            "success, return | final: validation success, return |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for k, path in enumerate(paths):
        meta = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
        r = runs.get(int(meta["seed"]), {})
        steps = r.get("timesteps", meta["n_timesteps"])
        rows.append(f"| {k} | {meta['seed']} | {steps:,} | {r.get('wall_s', meta['wall_s']):,.0f} "
                    f"| {r.get('cpu_s', meta.get('cpu_s', float('nan'))):,.0f} "
                    f"| {meta['timesteps']:,} | {_val(meta.get('validation'))} "
                    f"| {_val(r.get('final_validation'))} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("name", help="the run set's folder under agents/checkpoints/")
    p.add_argument("--summary", type=Path, help="its runs' summary.json")
    args = p.parse_args(argv)
    try:
        if args.summary is not None and not args.summary.is_file():
            raise ValueError(f"--summary {args.summary}: not a file")
        print(table(args.name, args.summary))
    except ValueError as exc:
        print(f"run_set_table: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
