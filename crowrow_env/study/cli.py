"""The ``crowrow`` command line (also ``python -m crowrow_env``).

* ``crowrow reproduce``: the paper's study (Table I, Figs. 6-8) under ``results/paper/``.
* ``crowrow evaluate SPEC [SPEC ...]``: any policy specs on a scenario's test seeds.
* ``crowrow sweep``: RMSE of e_x against v_d for each controller (``sweep.png``);
  geometry features and 3 seeds by default.
* ``crowrow train CONFIG``: train an SB3 agent from ``configs/agents/<name>.yaml``
  (``agents.training``, imported at run time: the env package never imports agents).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np


def _at_least(lo: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        value = int(text)
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {value}")
        return value
    parse.__name__ = f"integer >= {lo}"
    return parse


def _positive_float(text: str) -> float:
    value = float(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def _common(p: argparse.ArgumentParser, scenario: str, out: str) -> None:
    p.add_argument("--policies", nargs="+", default=None,
                   help="policy specs 'package.module:Name' (default: the three baselines)")
    p.add_argument("--scenario", default=scenario)
    p.add_argument("--seeds", type=_at_least(1), default=5, help="number of test seeds")
    p.add_argument("--duration", type=_positive_float, default=None,
                   help="simulated seconds")
    p.add_argument("--feature-source", default="perception",
                   choices=["geometry", "perception"])
    p.add_argument("--dynamics", default="pybullet", choices=["pybullet", "kinematic"])
    p.add_argument("--image-size", type=_at_least(8), nargs=2, default=(640, 480),
                   metavar=("W", "H"))
    p.add_argument("--workers", type=_at_least(1), default=2)
    p.add_argument("--out", type=Path, default=Path(out))
    p.add_argument("--no-progress", action="store_true")


def main(argv: list[str] | None = None) -> int:
    from crowrow_env.study.reproduce import StudySetupError

    parser = argparse.ArgumentParser(prog="crowrow", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="the paper's comparative study")
    _common(rep, "paper", "results/paper")
    ev = sub.add_parser("evaluate", help="evaluate policy specs, print the table")
    _common(ev, "paper", "results/evaluate")
    sw = sub.add_parser("sweep", help="RMSE of e_x against v_d")
    _common(sw, "paper", "results/paper")
    sw.add_argument("--speeds", type=_positive_float, nargs="+",
                    default=[0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    sw.set_defaults(feature_source="geometry", seeds=3)  # 6 speeds: keep it minutes
    training = importlib.import_module("agents.training")
    training.add_arguments(sub.add_parser("train", help="train an SB3 agent from a config"))
    args = parser.parse_args(argv)
    if args.command == "train":
        return training.main(args)
    try:
        return _command(args)
    except StudySetupError as exc:  # raised before any episode runs
        parser.error(str(exc))


def _command(args: argparse.Namespace) -> int:
    from crowrow_env.study.reproduce import DEFAULT_POLICIES, run_study, table_markdown

    policies = tuple(args.policies) if args.policies else DEFAULT_POLICIES
    kw = dict(policies=policies, scenario=args.scenario, n_seeds=args.seeds,
              duration=args.duration, feature_source=args.feature_source,
              dynamics=args.dynamics, image_size=tuple(args.image_size),
              workers=args.workers, progress=not args.no_progress)
    if args.command in ("reproduce", "evaluate"):
        table = run_study(out=args.out, **kw)
        print(table_markdown(table))
        print(f"wrote {args.out}/table1.md, table1.json" +
              (", fig6.png, fig7.png, fig8.png" if args.command == "reproduce" else ""))
        if table["errors"]:
            print(f"{len(table['errors'])} episode(s) failed; see table1.json 'errors'",
                  file=sys.stderr)
            return 1
        return 0
    from crowrow_env.study.figures import speed_sweep

    rows: dict[str, tuple[list[float], list[float]]] = {}
    success: dict[str, list[float]] = {}
    summary = []
    failed = 0
    for v in args.speeds:
        table = run_study(out=None, v_d=v, **kw)
        for name, c in table["controllers"].items():
            none = {"mean": None, "ci95": None, "n": 0}
            st = c["metrics"].get("rmse_x_v", none)
            mean, ci = rows.setdefault(name, ([], []))
            mean.append(np.nan if st["mean"] is None else st["mean"])
            ci.append(0.0 if st["ci95"] is None else st["ci95"])
            succ = c["metrics"].get("is_success", none)["mean"]
            success.setdefault(name, []).append(np.nan if succ is None else succ)
            summary.append({"v_d": v, "controller": name, "rmse_x_v": st,
                            "success": c["metrics"].get("is_success", none)})
        failed += len(table["errors"])
    args.out.mkdir(parents=True, exist_ok=True)
    speed_sweep(np.asarray(args.speeds), {k: (np.asarray(m), np.asarray(c))
                                          for k, (m, c) in rows.items()},
                args.out / "sweep.png",
                success={k: np.asarray(v) for k, v in success.items()})
    (args.out / "sweep.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    for row in summary:
        print(row)
    print(f"wrote {args.out}/sweep.png, sweep.json")
    if failed:
        print(f"{failed} episode(s) failed", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
