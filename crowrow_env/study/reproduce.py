"""``crowrow reproduce``: the paper's comparative study (Sec. VI, Table I, Figs. 6-8).

Runs every controller spec on the ``paper`` scenario over the scenario's TEST seeds
(field layout, miscalibration draw, noise and lag all follow from the seed), in
parallel worker processes, and writes under ``--out`` (default ``results/paper/``):

* ``table1.md`` and ``table1.json``: the Table I metrics (mean and 95% CI over seeds)
  beside the paper's numbers, and the task metrics beyond the paper;
* ``fig6.png``, ``fig7.png``, ``fig8.png``: the paper's figures for the first seed.

``table1.json`` follows :data:`TABLE1_SCHEMA` (a JSON Schema, documented in ``docs/env.md``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from crowrow_env.env import DYNAMICS, FEATURE_SOURCES, MISCALIBRATE_MODES
from crowrow_env.scenario import load_scenario
from crowrow_env.study.errors import StudyInterrupted, StudySetupError
from crowrow_env.study.evaluation import EpisodeResult, aggregate, block_seeds, resolve_policy
from crowrow_env.study.formatting import clean as _clean
from crowrow_env.study.formatting import column_names as _names
from crowrow_env.study.formatting import mean_ci as _fmt
from crowrow_env.study.outputs import (
    OutputDirError,
    OutputSet,
    atomic_write_text,
    check_out_dir,
    write_output_set,
)
from crowrow_env.study.runner import (
    Backend,
    EpisodeJob,
    EpisodeOutcome,
    RunInterrupted,
    miscalibrate_override,
    run_jobs,
)

DEFAULT_POLICIES = ("baselines:IBVS", "baselines:RIBVS", "baselines:UVC")

#: Table I of the paper (ROS-Gazebo, SoyBot, v_d = 1.5 m/s).
PAPER_TABLE1 = {
    "IBVS": {"rmse_x_v": 76.92, "rmse_y_v": 20.42, "rmse_theta_v": 0.321,
             "mad_omega": 0.261, "mad_omega_wheels": 0.448},
    "RIBVS": {"rmse_x_v": 35.06, "rmse_y_v": 19.14, "rmse_theta_v": 0.198,
              "mad_omega": 0.0430, "mad_omega_wheels": 0.0737},
    "UVC": {"rmse_x_v": 35.71, "rmse_y_v": 25.71, "rmse_theta_v": 0.214,
            "mad_omega": 0.0533, "mad_omega_wheels": 0.0914},
}
TABLE1_ROWS = (("rmse_x_v", "RMSE x_v", "px"), ("rmse_y_v", "RMSE y_v", "px"),
               ("rmse_theta_v", "RMSE θ_v", "rad"), ("mad_omega", "MAD ω", "rad/s"),
               ("mad_omega_wheels", "MAD ω_L, ω_R", "rad/s"))
TASK_ROWS = (("rms_cross_track", "RMS cross-track", "m"),
             ("max_abs_cross_track", "max abs. cross-track", "m"),
             ("rms_heading_error", "RMS heading error", "rad"),
             ("plants_damaged", "plants damaged", "count"),
             ("detection_rate", "valid features", "fraction"),
             ("is_success", "success", "fraction"))
#: The reaching transient and the steady following
#: (:func:`~crowrow_env.study.metrics.phase_metrics`).
PHASE_ROWS = (("reach_time", "reach time (first row primitive)", "s"),
              ("steady_rmse_x_v", "RMSE x_v, second half", "px"),
              ("steady_rmse_theta_v", "RMSE θ_v, second half", "rad"),
              ("steady_mad_omega", "MAD ω, second half", "rad/s"),
              ("steady_mad_omega_wheels", "MAD ω_L, ω_R, second half", "rad/s"))

_STAT = {"type": "object", "required": ["mean", "ci95", "n"],
         "properties": {"mean": {"type": ["number", "null"]},
                        "ci95": {"oneOf": [{"type": "null"}, {
                            "type": "array", "items": {"type": "number"},
                            "minItems": 2, "maxItems": 2}]},
                        "n": {"type": "integer"}}}
#: JSON Schema of ``table1.json``.
TABLE1_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "required": ["schema", "scenario", "feature_source", "dynamics", "v_d", "duration",
                 "seeds", "controllers", "paper", "elapsed_s"],
    "properties": {
        "schema": {"const": "crowrow.table1/1"},
        "scenario": {"type": "string"},
        "feature_source": {"enum": list(FEATURE_SOURCES)},
        "dynamics": {"enum": list(DYNAMICS)},
        "v_d": {"type": "number"}, "duration": {"type": "number"},
        "miscalibrate": {"enum": list(MISCALIBRATE_MODES)},
        "seeds": {"type": "array", "items": {"type": "integer"}},
        "elapsed_s": {"type": "number"},
        "controllers": {"type": "object", "additionalProperties": {
            "type": "object", "required": ["spec", "metrics", "episodes"],
            "properties": {
                "spec": {"type": "string"},
                "metrics": {"type": "object", "additionalProperties": _STAT},
                "episodes": {"type": "array", "items": {
                    "type": "object", "required": ["seed", "metrics"],
                    "properties": {"seed": {"type": "integer"},
                                   "metrics": {"type": "object", "additionalProperties": {
                                       "type": ["number", "null"]}}}}}}}},
        "paper": {"type": "object"},
        "incomplete": {"type": "boolean"},
        "missing": {"type": "array", "items": {
            "type": "object", "required": ["spec", "seed"],
            "properties": {"spec": {"type": "string"}, "seed": {"type": "integer"}}}},
        "errors": {"type": "array", "items": {
            "type": "object", "required": ["spec", "seed", "error"],
            "properties": {"spec": {"type": "string"}, "seed": {"type": "integer"},
                           "error": {"type": "string"}}}},
    },
}


#: The files ``reproduce`` and ``evaluate`` write under ``--out`` (one consistent set).
STUDY_FILES = ("table1.md", "table1.json", "fig6.png", "fig7.png", "fig8.png")


def run_study(policies: tuple[str, ...] = DEFAULT_POLICIES, scenario: str = "paper",
              n_seeds: int = 5, duration: float | None = None,
              feature_source: str = "perception", dynamics: str = "pybullet",
              image_size: tuple[int, int] = (640, 480), v_d: float | None = None,
              workers: int = 2, out: Path | None = Path("results/paper"),
              progress: bool = True, written: list[Path] | None = None,
              miscalibrate: str | None = "belief",
              notes: list[str] | None = None,
              backend: Backend | None = None) -> dict[str, Any]:
    """Run the study; write the table and figures under ``out`` (if not None).

    Every policy spec, the scenario, the number of seeds and ``out`` are checked before
    any episode runs (:class:`StudySetupError`). ``written``, if given, receives the
    paths of the files actually written (no figures when no episode of the first seed
    ran); ``notes`` a line saying which earlier outputs were replaced or removed
    (:class:`~crowrow_env.study.outputs.OutputSet`). Ctrl-C stops the workers, writes
    the finished episodes as a table marked ``incomplete`` and raises
    :class:`StudyInterrupted`.
    ``miscalibrate``: ``"belief"`` (default, the paper's Table I), ``"camera"`` or None
    (the scenario's own), see :data:`~crowrow_env.study.runner.MISCALIBRATE_MODES`.
    ``backend``: where the episodes run (default a
    :class:`~crowrow_env.study.runner.LocalBackend` of ``workers`` processes; e.g. a
    :class:`~crowrow_env.study.ray_backend.RayBackend`); the table does not depend on it.
    """
    try:
        overrides: dict[str, Any] = miscalibrate_override(miscalibrate)
    except ValueError as exc:
        raise StudySetupError(str(exc)) from exc
    if duration is not None:
        overrides["duration"] = float(duration)
    if v_d is not None:
        overrides["v_d"] = float(v_d)
    policies = tuple(dict.fromkeys(policies))  # a spec given twice runs once
    names = _names(policies)
    try:  # fail before any episode runs, not once per episode
        for spec in policies:
            resolve_policy(spec)
        sc = load_scenario(scenario, overrides or None)
        seeds = block_seeds(sc, n_seeds, "dev")
        if out is not None:
            check_out_dir(out)
    except (ValueError, OutputDirError) as exc:
        raise StudySetupError(str(exc)) from exc
    env_kwargs = {"scenario": scenario, "scenario_overrides": overrides or None,
                  "feature_source": feature_source, "dynamics": dynamics,
                  "image_size": image_size}
    jobs = [EpisodeJob(spec, env_kwargs, s, keep_trace=s == seeds[0])
            for spec in policies for s in seeds]
    t0 = time.perf_counter()
    results: dict[str, list[EpisodeResult]] = {spec: [] for spec in policies}
    errors: list[dict[str, Any]] = []

    def report(o: EpisodeOutcome) -> None:
        tqdm.write(f"episode {o.job.spec} seed {o.job.seed} failed: {o.error}")

    missing: list[dict[str, Any]] = []
    try:
        outcomes = run_jobs(jobs, workers=workers, progress=progress,
                            desc=f"{scenario} study", on_error=report, backend=backend)
    except RunInterrupted as stop:
        outcomes = stop.outcomes
        missing = [{"spec": j.spec, "seed": j.seed} for j in stop.missing]
    for o in outcomes:
        if o.result is not None:
            results[o.job.spec].append(o.result)
        else:
            errors.append({"spec": o.job.spec, "seed": o.job.seed, "error": o.error})
    for res in results.values():
        res.sort(key=lambda r: r.seed)
    elapsed = time.perf_counter() - t0
    table = {
        "schema": "crowrow.table1/1", "scenario": sc.name, "feature_source": feature_source,
        "dynamics": dynamics, "v_d": sc.v_d, "duration": sc.duration, "seeds": seeds,
        "elapsed_s": elapsed, "paper": PAPER_TABLE1, "errors": errors,
        "miscalibrate": getattr(sc, "miscalibrate", "belief"),
        "incomplete": bool(missing), "missing": missing,
        "controllers": {
            names[spec]: {
                "spec": spec,
                "metrics": {k: v.as_dict(point="mean") for k, v in aggregate(res).items()},
                "episodes": [{"seed": r.seed, "metrics": {k: _clean(v) for k, v in
                                                          r.metrics.items()}} for r in res],
            } for spec, res in results.items()},
    }
    first = {names[s]: r[0].trace for s, r in results.items() if r and r[0].seed == seeds[0]}
    files = write_output_set(out, STUDY_FILES,
                             lambda outputs: write_outputs(table, first, outputs.out, outputs),
                             written, notes)
    if missing:
        raise StudyInterrupted.after(len(outcomes), len(jobs), missing, files,
                                     Path(out) / "table1.json" if out is not None else None)
    return table


def is_table1(table: dict[str, Any]) -> bool:
    """Whether a study is the paper's Table I: the paper's scenario and controllers."""
    return table["scenario"] == "paper" and bool(table["controllers"]) and all(
        n in table["paper"] for n in table["controllers"])


def table_markdown(table: dict[str, Any]) -> str:
    """The study's table as Markdown: titled "Table I reproduced" (ours beside the
    paper's values) for the paper's controllers on the paper's scenario, else "Policy
    evaluation" (the paper's column only beside a controller the paper reports); then
    the task metrics and the two phases. Values: mean [95% interval]."""
    names = list(table["controllers"])
    paper_names = [n for n in names if n in table["paper"]]
    title = "Table I reproduced" if is_table1(table) else "Policy evaluation (Table I metrics)"
    lines = [f"# {title}: scenario `{table['scenario']}`, "
             f"{table['feature_source']} features, {table['dynamics']} dynamics, "
             f"v_d = {table['v_d']} m/s, {table['duration']} s, "
             + ("true camera miscalibrated (`miscalibrate: camera`), "
                if table.get("miscalibrate") == "camera" else "")
             + f"{len(table['seeds'])} dev seeds (mean [95% interval]: Student t inside "
               "the metric's range; a rate: Wilson)", ""]
    if table.get("incomplete"):
        lines += ["**INCOMPLETE: interrupted before these episodes finished:** "
                  + ", ".join(f"{m['spec']} seed {m['seed']}" for m in table["missing"]), ""]
    heads = [h for n in names for h in ((f"{n} (ours)", f"{n} (paper)")
                                        if n in paper_names else (n,))]
    lines += ["| metric | unit | " + " | ".join(heads) + " |",
              "|---|---|" + "---|" * len(heads)]
    for key, label, unit in TABLE1_ROWS:
        cells = []
        for n in names:
            cells.append(_fmt(table["controllers"][n]["metrics"].get(key)))
            if n in paper_names:
                paper = table["paper"][n].get(key)
                cells.append("n/a" if paper is None else f"{paper:g}")
        lines.append(f"| {label} | {unit} | " + " | ".join(cells) + " |")
    lines += ["", "## Task metrics (against the true row)", "",
              "| metric | unit | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for key, label, unit in TASK_ROWS:
        cells = [_fmt(table["controllers"][n]["metrics"].get(key)) for n in names]
        lines.append(f"| {label} | {unit} | " + " | ".join(cells) + " |")
    n_seeds = len(table["seeds"])
    lines += ["", "## Reaching and steady following (the run's second half)", "",
              "| metric | unit | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for key, label, unit in PHASE_ROWS:
        cells = [_fmt(table["controllers"][n]["metrics"].get(key), n_seeds) for n in names]
        lines.append(f"| {label} | {unit} | " + " | ".join(cells) + " |")
    lines += ["", f"Seeds: {table['seeds']}. Wall time: {table['elapsed_s']:.0f} s.", ""]
    for e in table.get("errors", []):
        lines.append(f"- FAILED: {e['spec']} seed {e['seed']}: "
                     f"{e['error'].splitlines()[0]}")
    return "\n".join(lines)


def write_outputs(table: dict[str, Any], traces: dict[str, dict[str, Any]],
                  out: Path, outputs: OutputSet | None = None) -> list[Path]:
    """Write table1.md, table1.json and (given a trace) fig6-8.png under ``out``, for
    the first seed, each atomically; returns the paths written. The earlier outputs of
    :data:`STUDY_FILES` this call does not write are removed (``outputs`` records what
    was replaced and removed)."""
    from crowrow_env.study.figures import fig6, fig7, fig8
    from crowrow_env.vision.camera import CameraModel

    out.mkdir(parents=True, exist_ok=True)
    outputs = outputs if outputs is not None else OutputSet(out, STUDY_FILES)
    outputs.add(atomic_write_text(out / "table1.md", table_markdown(table)))
    outputs.add(atomic_write_text(out / "table1.json", json.dumps(table, indent=2)))
    traces = {k: v for k, v in traces.items() if v}
    if traces:
        seed = table["seeds"][0]
        H = CameraModel().H  # features are in the true camera's pixels at any image_size
        fig6(traces, H, out / "fig6.png", seed=seed)
        fig7(traces, out / "fig7.png", seed=seed)
        fig8(traces, out / "fig8.png", seed=seed)
        for name in ("fig6.png", "fig7.png", "fig8.png"):
            outputs.add(out / name)
    return outputs.finish()
