"""The ``crowrow`` command line (also ``python -m crowrow_env``).

* ``crowrow reproduce [SPEC ...]``: the paper's study (Table I, Figs. 6-8); writes
  table1.md, table1.json, fig6.png, fig7.png, fig8.png under ``results/paper/``.
* ``crowrow evaluate SPEC [SPEC ...]``: any policy specs on a scenario's dev seeds;
  prints the table and writes the same files under ``results/evaluate/``.
* ``crowrow sweep``: RMSE of e_x against v_d for each controller; writes sweep.png and
  sweep.json under ``results/paper/`` (geometry features and 3 seeds by default).
* ``crowrow leaderboard``: every policy on every track and scenario of
  ``configs/leaderboard.yaml``, ranked; writes leaderboard.md, leaderboard.json and
  leaderboard.png under ``results/leaderboard/``.
* ``crowrow field``: whole fields with interventions (``crowrow_env.study.field``, the
  flags of ``python -m crowrow_env.study.field``); writes field.json and field.png.
* ``crowrow train CONFIG [--runs N]``: train an SB3 agent (N runs) from a config; writes
  logs, checkpoints and their metadata under ``runs/<name>/<seed>/`` (``agents.training``,
  imported at run time: the env package never imports agents).

``reproduce``, ``evaluate``, ``sweep`` and ``leaderboard`` run their episodes on
``--backend local`` (``--workers`` processes, the default) or ``--backend ray`` (one Ray
task per episode, on a local Ray or on the cluster at ``--address``; the same results).

A policy SPEC is ``package.module:Name``: a class with ``from_env(env)`` (the baselines
``baselines:IBVS``, ``baselines:RIBVS``, ``baselines:UVC``) or a factory ``f(env)``
returning an object with SB3's ``predict``. Every spec is checked before any episode runs.
"""

# Each subcommand is one Subcommand in SUBCOMMANDS: a function that adds its options to
# its parser and a function that runs it (returning the exit status).

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Keeps the descriptions' line breaks and shows every option's default (an option
    whose help already says its default, in words, keeps only those words)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default:" in text or action.default in (None, False, []):
            return text
        return super()._get_help_string(action)


def _at_least(lo: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        value = int(text)
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {value}")
        return value
    parse.__name__ = f"integer >= {lo}"
    return parse


def _int_in(lo: int, hi: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        value = int(text)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {value}")
        return value
    parse.__name__ = f"integer in [{lo}, {hi}]"
    return parse


def _positive_float(text: str) -> float:
    value = float(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def _study_options(p: argparse.ArgumentParser, out: str) -> None:
    """The options of every study subcommand (policies, scenario, seeds, ..., --out)."""
    from crowrow_env.env import DYNAMICS, FEATURE_SOURCES, MAX_IMAGE_SIDE, MISCALIBRATE_MODES
    from crowrow_env.scenario import available_scenarios
    from crowrow_env.study.reproduce import DEFAULT_POLICIES

    baselines = " ".join(DEFAULT_POLICIES)
    p.add_argument("specs", nargs="*", metavar="SPEC", default=[],
                   help="policy specs 'package.module:Name' (a class with from_env(env) or "
                        f"a factory f(env)); none given: the three baselines ({baselines})")
    p.add_argument("--policies", nargs="+", default=None, metavar="SPEC",
                   help="more policy specs, the same as the positional SPECs "
                        "(default: none)")
    p.add_argument("--scenario", default="paper",
                   help="a named scenario (" + ", ".join(available_scenarios())
                        + ") or the path of a scenario .yaml file")
    p.add_argument("--seeds", type=_at_least(1), default=5,
                   help="number of seeds (the first of the scenario's dev block, 1,000,000 on)")
    p.add_argument("--duration", type=_positive_float, default=None,
                   help="simulated seconds per episode (default: the scenario's, "
                        "60 s for paper)")
    p.add_argument("--feature-source", default="perception",
                   choices=list(FEATURE_SOURCES),
                   help="line features from the rendered image, frame by frame "
                        "(perception), from that detector inside a Kalman filter on the "
                        "row's ground line predicted by wheel odometry (tracked), or from "
                        "the exact geometry of the followed row plus the scenario's noise "
                        "(geometry)")
    p.add_argument("--dynamics", default="pybullet", choices=list(DYNAMICS),
                   help="the robot's simulation: PyBullet rigid bodies on the terrain, or "
                        "the lagged unicycle")
    p.add_argument("--image-size", type=_int_in(8, MAX_IMAGE_SIDE), nargs=2,
                   default=[640, 480], metavar=("W", "H"),
                   help=f"camera image size in pixels (perception input), each side in "
                        f"[8, {MAX_IMAGE_SIDE}]")
    p.add_argument("--miscalibrate", choices=list(MISCALIBRATE_MODES), default="belief",
                   help="belief: the controllers believe a miscalibrated camera (the "
                        "paper's Table I); camera: the true camera is miscalibrated and "
                        "the controllers believe the nominal one")
    _run_options(p, out)


#: The leaderboard's default --episode-timeout (s): 22 times its longest episode's CPU
#: time measured (26.8 s, docs/leaderboard.md), room for a loaded machine.
LEADERBOARD_EPISODE_TIMEOUT = 600.0


def _run_options(p: argparse.ArgumentParser, out: str,
                 episode_timeout: float | None = None) -> None:
    """Where the episodes run and where the outputs go: --workers, --backend, --address,
    --out, --no-progress, --episode-timeout and --resume (reproduce, evaluate, sweep and
    leaderboard)."""
    p.add_argument("--workers", type=_at_least(1), default=2,
                   help="parallel worker processes (1: run in this process); with "
                        "--backend ray and no --address, the local Ray's CPUs")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local: processes on this machine; ray: one Ray task per episode "
                        "(needs pip install \"crowrow-env[ray]\")")
    p.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="with --backend ray: join this Ray cluster (default: start a "
                        "local Ray of --workers CPUs)")
    p.add_argument("--out", type=Path, default=Path(out), help="output folder")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--episode-timeout", type=_positive_float, default=episode_timeout,
                   metavar="S",
                   help="an episode, or a policy module's import, that does not return "
                        "within S seconds is recorded as timed out and the run goes on "
                        f"(default: {'no bound' if episode_timeout is None else episode_timeout})")
    p.add_argument("--resume", action="store_true",
                   help="skip the episodes already in --out's journal "
                        "(<command>.journal.jsonl) and write the same tables as an "
                        "uninterrupted run")


def _backend(args: argparse.Namespace) -> contextlib.AbstractContextManager[Any]:
    """The episodes' backend of the options (:func:`crowrow_env.study.backends.open_backend`)."""
    from crowrow_env.study.backends import open_backend

    return open_backend(args)


def _specs(args: argparse.Namespace) -> tuple[str, ...]:
    from crowrow_env.study.reproduce import DEFAULT_POLICIES
    from crowrow_env.study.run_specs import expand_specs

    specs = expand_specs([*args.specs, *(args.policies or [])])
    return tuple(specs) if specs else DEFAULT_POLICIES


def _study_kwargs(args: argparse.Namespace) -> dict[str, object]:
    return dict(policies=_specs(args), scenario=args.scenario, n_seeds=args.seeds,
                duration=args.duration, feature_source=args.feature_source,
                dynamics=args.dynamics, image_size=tuple(args.image_size),
                workers=args.workers, progress=not args.no_progress,
                miscalibrate=args.miscalibrate)  # the caller adds backend= (see _backend)


def _wrote(files: list[Path]) -> str:
    if not files:
        return "wrote nothing"
    folder = files[0].parent
    if all(f.parent == folder for f in files):
        return f"wrote {folder}/: " + ", ".join(f.name for f in files)
    return "wrote " + ", ".join(str(f) for f in files)


# ---------------------------------------------------------------------------- reproduce
def _study_parser(out: str) -> Callable[[argparse.ArgumentParser], None]:
    return lambda p: _study_options(p, out)


def _run_study(args: argparse.Namespace) -> int:
    from crowrow_env.study.reproduce import run_study, table_markdown

    written: list[Path] = []
    notes: list[str] = []
    with _backend(args) as backend:
        table = run_study(out=args.out, written=written, notes=notes, backend=backend,
                          **_study_kwargs(args))
    print(table_markdown(table))
    print(_wrote(written))
    for line in notes:
        print(line)
    if table["errors"]:
        print(f"{len(table['errors'])} episode(s) failed; see {args.out / 'table1.json'} "
              f"'errors'", file=sys.stderr)
        return 1
    return 0


# -------------------------------------------------------------------------------- sweep
def _sweep_parser(p: argparse.ArgumentParser) -> None:
    _study_options(p, "results/paper")
    p.add_argument("--speeds", type=_positive_float, nargs="+",
                   default=[0.5, 1.0, 1.5, 2.0, 2.5, 3.0], metavar="V_D",
                   help="desired forward speeds v_d (m/s)")
    p.set_defaults(feature_source="geometry", seeds=3)  # 6 speeds: keep it minutes


def _run_sweep(args: argparse.Namespace) -> int:
    from crowrow_env.study.sweep import run_sweep

    written: list[Path] = []
    notes: list[str] = []
    with _backend(args) as backend:
        result = run_sweep(args.speeds, out=args.out, backend=backend, written=written,
                           notes=notes, **_study_kwargs(args))
    for row in result["rows"]:
        print(row)
    print(_wrote(written))
    for line in notes:
        print(line)
    if result["failed"]:
        print(f"{result['failed']} episode(s) failed", file=sys.stderr)
    return 1 if result["failed"] else 0


# -------------------------------------------------------------------------- leaderboard
def _leaderboard_parser(p: argparse.ArgumentParser) -> None:
    from crowrow_env.env import MISCALIBRATE_MODES

    p.add_argument("--config", type=Path, default=None,
                   help="leaderboard YAML (default: the packaged configs/leaderboard.yaml)")
    p.add_argument("--quick", action="store_true",
                   help="smoke test: the config's quick subset (2 seeds, short episodes)")
    p.add_argument("--seeds", type=_at_least(1), default=None,
                   help="test seeds per policy and scenario (default: the config's)")
    p.add_argument("--miscalibrate", choices=list(MISCALIBRATE_MODES), default=None,
                   help="override the config's miscalibration mode (default: the "
                        "config's, camera)")
    from crowrow_env.study.leaderboard_add import add_options

    add_options(p)  # --add SPEC, --track, --against
    p.add_argument("--reference-cache", type=Path, default=None, metavar="DIR",
                   help="keep the analytic entries' episodes in DIR/episodes.jsonl and "
                        "read them back on a later run while the code, the libraries, "
                        "the env kwargs and the seed are the same (learned entries always "
                        "run); see docs/leaderboard.md")
    _run_options(p, "results/leaderboard", episode_timeout=LEADERBOARD_EPISODE_TIMEOUT)


def _run_leaderboard(args: argparse.Namespace) -> int:
    from crowrow_env.study.leaderboard import leaderboard_markdown
    from crowrow_env.study.leaderboard_add import check_options, run_from_args

    check_options(args)
    written: list[Path] = []
    notes: list[str] = []
    with _backend(args) as backend:
        table = run_from_args(args, backend, written, notes)
    print(leaderboard_markdown(table))
    print(_wrote(written))
    for line in notes:
        print(line)
    if table["errors"]:
        print(f"{len(table['errors'])} episode(s) failed; see "
              f"{args.out / 'leaderboard.json'} 'errors'", file=sys.stderr)
        return 1
    return 0


# ------------------------------------------------------------------------ the table
@dataclass(frozen=True)
class Subcommand:
    """One ``crowrow`` subcommand: ``configure`` adds its options, ``run`` runs it and
    returns the exit status. A :class:`~crowrow_env.study.reproduce.StudySetupError` (or
    another ValueError raised before any work) becomes a one-line usage error, exit 2."""

    name: str
    help: str
    description: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


SUBCOMMANDS: list[Subcommand] = [
    Subcommand("reproduce", "the paper's comparative study (Table I, Figs. 6-8)",
               "Run the policies (default: the three baselines) on the scenario's test "
               "seeds.\nPrints Table I and writes table1.md, table1.json, fig6.png, "
               "fig7.png and fig8.png\n(the figures for the first seed) under --out "
               "(default results/paper/).",
               _study_parser("results/paper"), _run_study),
    Subcommand("evaluate", "evaluate policy specs; prints the table, writes results/evaluate/",
               "Evaluate policy specs on the scenario's dev seeds, e.g.\n"
               "  crowrow evaluate baselines:RIBVS mypkg.agent:make --seeds 3\n"
               "Prints the table and writes table1.md, table1.json, fig6.png, fig7.png and "
               "fig8.png\nunder --out (default results/evaluate/ in the current folder).",
               _study_parser("results/evaluate"), _run_study),
    Subcommand("sweep", "RMSE of e_x against v_d; writes sweep.png, sweep.json",
               "RMSE of e_x against the desired speed v_d, per policy.\nWrites sweep.png "
               "and sweep.json under --out (default results/paper/).",
               _sweep_parser, _run_sweep),
    Subcommand("leaderboard", "rank every policy on every track; writes results/leaderboard/",
               "Run every policy of configs/leaderboard.yaml on every track and scenario "
               "over its test\nseeds, rank them, and write leaderboard.md, leaderboard.json "
               "and leaderboard.png\nunder --out (default results/leaderboard/).",
               _leaderboard_parser, _run_leaderboard),
    Subcommand("field", "whole fields with interventions; writes results/field/",
               "Drive whole fields (task='field') with interventions and write field.json "
               "and\nfield.png under --out (default results/field/), e.g.\n  crowrow field "
               "--scenario field_gaps --seeds validation:8",
               lambda p: _field().add_arguments(p), lambda a: _field().run_args(a)),
    Subcommand("train", "train an SB3 agent (or N runs) from a YAML config; writes runs/",
               "Train a Stable-Baselines3 agent from configs/agents/<name>.yaml (or a path), "
               "e.g.\n  crowrow train ppo_generalist --runs 5 --seed 0\nWrites TensorBoard logs, "
               "checkpoints with their metadata, evaluations.npz, the model\nselected on "
               "the validation seeds and final.zip under runs/<name>/<seed>/; with\n"
               "--runs, runs/<name>/summary.png and summary.json.",
               lambda p: _training().add_arguments(p), lambda a: _training().main(a)),
]


def _field() -> Any:
    """``crowrow_env.study.field``, imported when ``crowrow field`` runs."""
    return importlib.import_module("crowrow_env.study.field")


def _training() -> Any:
    """``agents.training``, imported at run time (the env package never imports agents)."""
    return importlib.import_module("agents.training")


def build_parser() -> argparse.ArgumentParser:
    """The ``crowrow`` parser, one subparser per entry of :data:`SUBCOMMANDS`."""
    parser = argparse.ArgumentParser(prog="crowrow", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for cmd in SUBCOMMANDS:
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.description,
                           formatter_class=_Formatter)
        cmd.configure(p)
        p.set_defaults(_run=cmd.run)
    return parser


#: The exit status after Ctrl-C (128 + SIGINT, as a shell reports it); after SIGTERM it
#: is 143 (128 + SIGTERM).
EXIT_INTERRUPTED = 130


def main(argv: list[str] | None = None) -> int:
    """Run ``crowrow``; returns the exit status: 0, 1 (an episode failed, or the results
    could not be written: one line, the folder keeps its previous outputs), 2 (a usage
    error, before any episode runs) or 128 + the signal's number for Ctrl-C (130) and
    SIGTERM (143): the finished episodes are written as a table marked incomplete, and
    one line says where."""
    from crowrow_env.config import ConfigError
    from crowrow_env.study import signals
    from crowrow_env.study.errors import StudyInterrupted, StudySetupError
    from crowrow_env.study.outputs import OutputWriteError
    from crowrow_env.study.timeouts import set_import_timeout

    if "" not in sys.path and os.getcwd() not in sys.path:
        # policy specs resolve from the current folder, as under `python -m crowrow_env`
        sys.path.insert(0, os.getcwd())
    parser = build_parser()
    args = parser.parse_args(argv)
    signals.reset()
    set_import_timeout(getattr(args, "episode_timeout", None))
    try:
        with signals.stop_signals_raise():
            return int(args._run(args))
    except (StudySetupError, ConfigError) as exc:  # raised before any episode runs
        parser.exit(2, f"crowrow {args.command}: error: {exc}\n")
    except OutputWriteError as exc:
        print(f"crowrow {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except StudyInterrupted as stop:
        print(f"crowrow {args.command}: {stop.message}", file=sys.stderr)
        return signals.exit_status()
    except KeyboardInterrupt as stop:
        print(f"crowrow {args.command}: "
              f"{getattr(stop, 'message', 'interrupted before any result was written')}",
              file=sys.stderr)
        return signals.exit_status()
    finally:
        set_import_timeout(None)
    return 2  # not reached: parser.exit raises SystemExit


if __name__ == "__main__":
    sys.exit(main())
