"""The whole-field study: run a policy over fields with interventions, the field
metrics, and the top-down figure (docs/field.md).

**Interventions.** An intervention is what a person does when the episode would have
terminated (``info["failure"]``: the boundary, entry damage, a missed row, tipping): the
robot is placed back on the row it was in, and the field goes on. Here the env is reset
with the same seed (the same field, cameras, lag and noise streams) and the reset
option ``start_pose`` (:data:`crowrow_env.env.RESET_OPTIONS`): on the target row's
centre line, heading the way it is driven, 1 m before its start for a failure in the
headland or an entry, at the failure's position along the row (at most 1 m before its
end) in a row. At most ``max_interventions`` per field; a field ends when its last row
is completed, or at a segment's duration limit.

**Metrics** (:func:`field_summary`), over the fields of a run:

* ``rows_completed``: rows completed before the first intervention (mean per field);
* ``covered``: the fraction of fields covered without an intervention, with its
  Clopper-Pearson 95% interval (``statsmodels``);
* ``switch_time``: the mean time per switch (s), a row's end to the next row's
  ``in_row``;
* ``headland_overrun``: the largest and the mean overrun of the switches that
  succeeded (m beyond the headland's outer edge);
* ``damage_per_entry``: plants damaged per row entry (mean);
* ``rmse_in_row``: RMS cross-track error in the rows (m), pooled over the fields;
* ``rmse_x_v_in_row``: RMSE of x_v in the rows (px, the 640x480 feature frame of
  Table I): the measured features' x_v over the valid frames of the ``in_row`` phase,
  pooled over the fields;
* ``distance``: metres driven in all, ``interventions``, and
  ``distance_between_interventions`` (m; the total distance when there was none,
  flagged by ``interventions == 0``).

``python -m crowrow_env.study.field --policy baselines:RowSwitcher --scenario field
--seeds validation:3 --out results/field`` writes ``field.json`` and ``field.png``.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from crowrow_env.study.evaluation import block_seeds
from crowrow_env.study.specs import make_policy

#: Colours (RGB 0..1) of the phases in the figure.
PHASE_COLOURS = {"entering": (0.9, 0.5, 0.0), "in_row": (0.1, 0.45, 0.85),
                 "headland": (0.75, 0.1, 0.6)}


@dataclass
class FieldRun:
    """One field driven with interventions: per segment metrics and the path."""

    seed: int
    segments: list[dict[str, Any]] = field(default_factory=list)
    interventions: int = 0
    distance: float = 0.0
    rows_first_pass: int = 0
    covered: bool = False
    path: list[tuple[float, float, str]] = field(default_factory=list, repr=False)
    failures: list[tuple[float, float, str]] = field(default_factory=list)
    #: the sum of x_v^2 (px^2) and the count of the valid ``in_row`` frames
    x_v_sq: float = 0.0
    x_v_n: int = 0
    steps: int = 0


def _resume_pose(env: Any, info: dict[str, Any]) -> tuple[float, float, float]:
    """Where an intervention puts the robot back (module docstring)."""
    task = env.task
    off, d = task._target()
    u = -1.0 if info["phase"] != "in_row" else min(task._along(info["pose"][0]),
                                                    task.L - 1.0)
    x = u if d > 0 else task.L - u
    return x, off, 0.0 if d > 0 else math.pi


def run_field(env: gym.Env, policy: Any, seed: int, max_interventions: int = 20,
              path_every: int = 10) -> FieldRun:
    """Drive the field of ``seed`` with ``policy`` (a spec, class or factory), with
    interventions (module docstring); the path is sampled every ``path_every`` steps."""
    base = env.unwrapped
    run = FieldRun(int(seed))
    options: dict[str, Any] | None = None
    while True:
        obs, info = env.reset(seed=int(seed), options=options)
        pol = make_policy(policy, env)
        start, n = True, 0
        while True:
            action, _ = pol.predict(obs, None, np.array([start]), True)
            start = False
            obs, _, term, trunc, info = env.step(
                np.asarray(action, np.float32).reshape(env.action_space.shape))
            n += 1
            if info["phase"] == "in_row":
                f = info["features_measured"]
                if f[3] > 0.5:
                    run.x_v_sq += float(f[0]) ** 2
                    run.x_v_n += 1
            if n % path_every == 0:
                run.path.append((info["pose"][0], info["pose"][1], info["phase"]))
            if term or trunc:
                break
        m = dict(info["success_metrics"])
        run.segments.append(m)
        run.steps += n
        run.distance += info["distance"]
        if run.interventions == 0:
            run.rows_first_pass = m["rows_completed"]
            run.covered = bool(info["is_success"])
        if info["failure"] is None or run.interventions >= max_interventions:
            return run
        run.interventions += 1
        run.failures.append((info["pose"][0], info["pose"][1], info["failure"]))
        options = {"start_pose": _resume_pose(base, info)}


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def field_summary(runs: list[FieldRun]) -> dict[str, Any]:
    """The field metrics of ``runs`` (module docstring)."""
    from statsmodels.stats.proportion import proportion_confint

    segs = [s for r in runs for s in r.segments]
    switches = [t for s in segs for t in s["switch_times"]]
    overruns = [o for s in segs for o in s["headland_overruns"]]
    entries = [e for s in segs for e in s["entry_damages"]]
    n_in = [(s["rms_cross_track"], s["in_row_distance"]) for s in segs
            if math.isfinite(s["rms_cross_track"]) and s["in_row_distance"] > 0]
    w = sum(d for _, d in n_in)
    rmse = math.sqrt(sum(r * r * d for r, d in n_in) / w) if w > 0 else float("nan")
    covered = sum(r.covered for r in runs)
    lo, hi = proportion_confint(covered, len(runs), alpha=0.05, method="beta") if runs \
        else (float("nan"), float("nan"))
    interventions = sum(r.interventions for r in runs)
    distance = sum(r.distance for r in runs)
    n_xv = sum(r.x_v_n for r in runs)
    return {
        "fields": len(runs), "rows_completed": _mean([r.rows_first_pass for r in runs]),
        "covered": covered / len(runs) if runs else float("nan"),
        "covered_ci95": [float(lo), float(hi)],
        "switch_time": _mean(switches), "switches": len(switches),
        "headland_overrun_max": max(overruns) if overruns else float("nan"),
        "headland_overrun_mean": _mean(overruns),
        "damage_per_entry": _mean(entries), "entries": len(entries),
        "rmse_in_row": rmse,
        "rmse_x_v_in_row": math.sqrt(sum(r.x_v_sq for r in runs) / n_xv) if n_xv
        else float("nan"), "distance": distance, "interventions": interventions,
        "distance_between_interventions": distance / max(1, interventions),
        "failures": [f for r in runs for f in r.failures],
    }


def field_figure(env: gym.Env, run: FieldRun, path: Path) -> None:
    """The top-down path over the whole field, one colour per phase, the row ends and
    entries marked (dots where the phase changes), interventions as crosses."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = env.unwrapped
    fld = base.field
    fig, ax = plt.subplots(figsize=(4.2, 7.0))
    pl = fld.plants
    ax.scatter(pl.y, pl.x, s=2.5, c="#6fbf5f", linewidths=0)
    b = base.task._edge
    ax.add_patch(matplotlib.patches.Rectangle((b.y0, b.x0), b.y1 - b.y0, b.x1 - b.x0,
                                              fill=False, ls="--", lw=0.8, ec="0.4"))
    pts = run.path
    for k in range(1, len(pts)):
        (x0, y0, _), (x1, y1, ph) = pts[k - 1], pts[k]
        if math.hypot(x1 - x0, y1 - y0) < 1.0:  # not across an intervention's jump
            ax.plot([y0, y1], [x0, x1], color=PHASE_COLOURS[ph], lw=1.4)
        if pts[k - 1][2] != ph:
            ax.plot(y1, x1, "o", ms=3.5, color=PHASE_COLOURS[ph], mec="k", mew=0.4)
    for x, y, _ in run.failures:
        ax.plot(y, x, "x", ms=7, color="red")
    for ph, c in PHASE_COLOURS.items():
        ax.plot([], [], color=c, lw=2, label=ph)
    ax.legend(loc="upper center", fontsize=7, ncol=3, bbox_to_anchor=(0.5, 1.07))
    ax.set_xlabel("y (m)")
    ax.set_ylabel("x (m, along the rows)")
    ax.set_aspect("equal")
    ax.invert_xaxis()  # +y (left) on the left, as seen from above heading +x
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def field_metrics(run: FieldRun) -> dict[str, float]:
    """One field's metrics for the leaderboard's ``field`` metric set
    (:data:`crowrow_env.study.metric_sets.FIELD`): rows completed before the first
    intervention, covered without one (1.0 / 0.0), interventions, distance (m) and the
    distance between interventions (m; the distance where there was none), the mean time
    per switch (s), the largest headland overrun of a switch that succeeded (m), the mean
    plants damaged per entry, the RMS cross-track error (m) and the RMSE of x_v (px) in
    the rows (NaN where the field had no switch, entry or row frame)."""
    s = field_summary([run])
    return {"rows_completed": float(run.rows_first_pass), "covered": float(run.covered),
            "interventions": float(run.interventions), "distance": run.distance,
            "distance_between_interventions": run.distance / max(1, run.interventions),
            "switch_time": s["switch_time"], "headland_overrun": s["headland_overrun_max"],
            "damage_per_entry": s["damage_per_entry"],
            "rms_cross_track_in_row": s["rmse_in_row"],
            "rmse_x_v_in_row": s["rmse_x_v_in_row"], "entries": float(s["entries"]),
            "switches": float(s["switches"]), "terminated": float(run.interventions > 0)}


def field_job(spec: str, env_kwargs: dict[str, Any], seed: int) -> Any:
    """One leaderboard episode of a ``field`` track: the field of ``seed`` driven by
    ``spec`` with interventions (:func:`run_field`), as an
    :class:`~crowrow_env.study.evaluation.EpisodeResult` holding :func:`field_metrics`."""
    from crowrow_env.study.evaluation import EpisodeResult

    env = gym.make("crowrow_env:CropRow-Field-Features-v1", **env_kwargs)
    try:
        run = run_field(env, spec, seed)
    finally:
        env.close()
    return EpisodeResult(int(seed), field_metrics(run), {}, run.interventions > 0, run.steps)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The study's flags (``python -m crowrow_env.study.field`` and ``crowrow field``)."""
    p.add_argument("--policy", default="baselines:RowSwitcher",
                   help="policy spec driving the fields (default: %(default)s)")
    p.add_argument("--scenario", default="field",
                   help="a whole-field scenario, field or field_gaps (default: %(default)s)")
    p.add_argument("--seeds", default="validation:3",
                   help="BLOCK:N, e.g. validation:3 (default: %(default)s)")
    p.add_argument("--feature-source", default="geometry",
                   help="geometry, perception or tracked (default: %(default)s)")
    p.add_argument("--dynamics", default="pybullet",
                   help="pybullet or kinematic (default: %(default)s)")
    p.add_argument("--miscalibrate", default="camera", choices=["belief", "camera"],
                   help="the true camera: the nominal one (belief) or drawn per episode "
                        "(camera) (default: %(default)s)")
    p.add_argument("--out", type=Path, default=Path("results/field"),
                   help="output folder (default: %(default)s)")


def plan(a: argparse.Namespace) -> tuple[dict[str, Any], list[int]]:
    """(env kwargs, seeds) of the study's flags, every flag checked before any episode:
    a bad one raises :class:`~crowrow_env.study.errors.StudySetupError`, one line."""
    from crowrow_env.dynamics import DYNAMICS
    from crowrow_env.scenario import load_scenario
    from crowrow_env.study.errors import StudySetupError
    from crowrow_env.study.specs import resolve_policy
    from crowrow_env.vision.sensing import FEATURE_SOURCES

    block, _, n = a.seeds.partition(":")
    for flag, v, table in (("--feature-source", a.feature_source, FEATURE_SOURCES),
                           ("--dynamics", a.dynamics, DYNAMICS)):
        if v not in table:
            raise StudySetupError(f"{flag} {v!r}: not one of {list(table)}")
    def fail(flag: str, value: str, exc: Exception | str) -> StudySetupError:
        return StudySetupError(f"{flag} {value!r}: {str(exc).splitlines()[0]}")

    if not n.isdigit() or int(n) < 1:
        raise fail("--seeds", a.seeds, "must be BLOCK:N with N >= 1, e.g. validation:3")
    try:
        sc = load_scenario(a.scenario, {"miscalibrate": a.miscalibrate})
    except ValueError as exc:
        raise fail("--scenario", a.scenario, exc) from exc
    if sc.layout is None or sc.coverage is None:
        raise fail("--scenario", a.scenario, "has no layout and coverage blocks (a whole "
                   "field: field, field_gaps)")
    try:
        seeds = block_seeds(sc, int(n), block)
    except ValueError as exc:
        raise fail("--seeds", a.seeds, exc) from exc
    try:
        resolve_policy(a.policy)
    except ValueError as exc:
        raise fail("--policy", a.policy, exc) from exc
    kwargs = {"scenario": a.scenario, "task": "field", "obs_type": "field_features",
              "feature_source": a.feature_source, "dynamics": a.dynamics,
              "scenario_overrides": {"miscalibrate": a.miscalibrate}}
    return kwargs, seeds


#: The columns of the table the study prints: (summary key, header).
TABLE = (("fields", "fields"), ("covered", "covered"), ("rows_completed", "rows"),
         ("interventions", "interventions"), ("distance", "distance (m)"),
         ("distance_between_interventions", "m between interventions"),
         ("switch_time", "s per switch"), ("headland_overrun_max", "overrun max (m)"),
         ("damage_per_entry", "plants per entry"),
         ("rmse_in_row", "RMS cross-track in rows (m)"),
         ("rmse_x_v_in_row", "RMSE x_v in rows (px)"))


def table(summary: dict[str, Any]) -> str:
    """The summary as a two-line Markdown table (:data:`TABLE`)."""
    def f(v: Any) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    return ("| " + " | ".join(h for _, h in TABLE) + " |\n|" + "---|" * len(TABLE) + "\n| "
            + " | ".join(f(summary[k]) for k, _ in TABLE) + " |")


def run_args(a: argparse.Namespace) -> int:
    """Run the study of the parsed flags; writes ``field.json`` and ``field.png`` under
    ``--out``, prints the summary as JSON and as a table; returns 0."""
    kwargs, seeds = plan(a)
    env = gym.make("crowrow_env:CropRow-Field-Features-v1", **kwargs)
    try:
        runs = [run_field(env, a.policy, s) for s in seeds]
        a.out.mkdir(parents=True, exist_ok=True)
        summary = field_summary(runs)
        out = {"policy": a.policy, "scenario": a.scenario, "seeds": seeds,
               "feature_source": a.feature_source, "dynamics": a.dynamics,
               "miscalibrate": a.miscalibrate, "summary": summary,
               "runs": [{k: v for k, v in asdict(r).items() if k != "path"} for r in runs]}
        (a.out / "field.json").write_text(json.dumps(out, indent=1, default=float) + "\n",
                                          encoding="utf-8")
        env.reset(seed=seeds[0])
        field_figure(env, runs[0], a.out / "field.png")
        print(json.dumps({k: v for k, v in summary.items() if k != "failures"}, indent=1))
        print(table(summary))
    finally:
        env.close()
    return 0


def main(argv: list[str] | None = None) -> None:
    """The study's command line (module docstring); bad input: one line, exit 2."""
    import sys

    from crowrow_env.study.errors import StudySetupError

    p = argparse.ArgumentParser(prog="python -m crowrow_env.study.field",
                                description="Drive whole fields with interventions.")
    add_arguments(p)
    a = p.parse_args(argv)
    try:
        run_args(a)
    except StudySetupError as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
