"""The learning curve of one training run on a learnable id, as a PNG: the training
episodes' return and length against decisions (each episode a dot, a 10-episode
running mean as a line), and an rl-zoo3 run's evaluations where it has them.

    PYTHONPATH=$PWD python experiments/learning_curves.py cleanrl results/cleanrl_ppo \
        --title "CleanRL-style PPO" --out docs/images/learn_cleanrl.png
    PYTHONPATH=$PWD python experiments/learning_curves.py rl_zoo3 logs/ppo/CropRowLearn-v1_1 \
        --title "rl-zoo3 PPO" --out docs/images/learn_rl_zoo3.png

``cleanrl``: the folder of ``experiments/cleanrl_ppo.py``'s ``episodes.csv``;
``rl_zoo3``: an rl-zoo3 log folder (SB3 ``Monitor`` files ``*.monitor.csv`` and
``evaluations.npz``).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np


def cleanrl_episodes(folder: Path) -> np.ndarray:
    """(step, return, length) rows of ``folder/episodes.csv``."""
    with open(folder / "episodes.csv", newline="", encoding="utf-8") as fh:
        rows = [(float(r["step"]), float(r["return"]), float(r["length"]))
                for r in csv.DictReader(fh)]
    if not rows:
        raise ValueError("episodes.csv has no episode")
    return np.array(rows)


def zoo_episodes(folder: Path) -> np.ndarray:
    """(step, return, length) rows of the Monitor files, the step counted over the
    episodes of every env in order of their end time."""
    rows = []
    for path in sorted(folder.glob("*.monitor.csv")):
        d = np.genfromtxt(path, delimiter=",", names=True, skip_header=1)
        rows += list(zip(np.atleast_1d(d["t"]), np.atleast_1d(d["r"]), np.atleast_1d(d["l"])))
    rows.sort()
    t, r, n = (np.array(c, float) for c in zip(*rows))
    return np.stack([np.cumsum(n), r, n], axis=1)


def running_mean(x: np.ndarray, k: int = 10) -> np.ndarray:
    c = np.cumsum(np.insert(x, 0, 0.0))
    lo = np.maximum(0, np.arange(1, len(x) + 1) - k)
    return (c[1:] - c[lo]) / (np.arange(1, len(x) + 1) - lo)


def plot(rows: np.ndarray, title: str, out: Path, evals: Path | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_r, ax_l) = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, col, label in ((ax_r, 1, "episode return"), (ax_l, 2, "episode length (decisions)")):
        ax.plot(rows[:, 0], rows[:, col], ".", ms=3, alpha=0.35, color="tab:blue",
                label="training episodes")
        ax.plot(rows[:, 0], running_mean(rows[:, col]), color="tab:blue",
                label="10-episode mean")
        ax.set_xlabel("decisions")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if evals is not None and evals.is_file():
        e = np.load(evals)
        ax_r.errorbar(e["timesteps"], e["results"].mean(1), e["results"].std(1), fmt="o-",
                      color="tab:orange", label="evaluations (deterministic)")
        ax_l.errorbar(e["timesteps"], e["ep_lengths"].mean(1), e["ep_lengths"].std(1),
                      fmt="o-", color="tab:orange", label="evaluations (deterministic)")
    ax_r.legend(fontsize=8, loc="upper left")
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("kind", choices=("cleanrl", "rl_zoo3"))
    p.add_argument("folder", type=Path)
    p.add_argument("--title", default="")
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args(argv)
    if not a.folder.is_dir():
        print(f"learning_curves: error: {a.folder} is not a folder", file=sys.stderr)
        return 2
    try:
        rows = cleanrl_episodes(a.folder) if a.kind == "cleanrl" else zoo_episodes(a.folder)
    except (OSError, ValueError) as exc:
        print(f"learning_curves: error: {a.folder}: no {a.kind} episodes ({exc})",
              file=sys.stderr)
        return 2
    plot(rows, a.title or a.kind, a.out,
         a.folder / "evaluations.npz" if a.kind == "rl_zoo3" else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
