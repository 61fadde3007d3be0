"""``crowrow sweep``: the RMSE of e_x (and the success rate) against the desired speed v_d.

The study (:func:`~crowrow_env.study.reproduce.run_study`) runs once per speed, with
``v_d`` overriding the scenario's; under ``out`` it writes ``sweep.png`` (RMSE of x_v with
its 95% CI, and the success rate, per policy against v_d) and ``sweep.json`` (one row
per speed and policy). Ctrl-C keeps the finished speeds: ``sweep.json`` then says
``incomplete`` and names the speeds done and missing.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crowrow_env.study.errors import StudyInterrupted, StudySetupError
from crowrow_env.study.outputs import (
    OutputDirError,
    OutputSet,
    atomic_write_text,
    check_out_dir,
    write_output_set,
)
from crowrow_env.study.reproduce import run_study

#: The files ``sweep`` writes under ``--out`` (one consistent set).
SWEEP_FILES = ("sweep.png", "sweep.json")


def run_sweep(speeds: Sequence[float], out: Path, backend: Any = None,
              written: list[Path] | None = None, notes: list[str] | None = None,
              **study: Any) -> dict[str, Any]:
    """Run the study at each of ``speeds`` (m/s) and write :data:`SWEEP_FILES` under
    ``out``; ``study`` are :func:`run_study`'s keywords (policies, scenario, n_seeds, ...).

    Returns ``{"rows": [...], "failed": n}`` (the rows of ``sweep.json``, the number of
    failed episodes). ``written`` receives the files written, ``notes`` a line on the
    earlier outputs replaced or removed. ``out`` is checked before any episode runs
    (:class:`StudySetupError`).
    """
    try:
        check_out_dir(out)
    except OutputDirError as exc:
        raise StudySetupError(str(exc)) from exc
    speeds = list(speeds)
    rows: dict[str, tuple[list[float], list[tuple[float, float]]]] = {}
    success: dict[str, list[float]] = {}
    summary: list[dict[str, Any]] = []
    failed = 0
    for v in speeds:
        try:
            table = run_study(out=None, v_d=v, backend=backend, **study)
        except StudyInterrupted as stop:  # keep the speeds that finished
            done = sorted({row["v_d"] for row in summary})
            text = json.dumps({"incomplete": True, "speeds_done": done,
                               "speeds_missing": [s for s in speeds if s not in done],
                               "rows": summary}, indent=2)
            files = write_output_set(out, SWEEP_FILES, lambda o, text=text: [
                o.add(atomic_write_text(o.out / "sweep.json", text))])
            raise StudyInterrupted(f"interrupted at v_d = {v} m/s; the {len(done)} "
                                   f"finished speed(s) are in {out / 'sweep.json'} "
                                   "(marked incomplete)", files, stop.missing) \
                from stop
        for name, c in table["controllers"].items():
            none = {"mean": None, "ci95": None, "n": 0}
            st = c["metrics"].get("rmse_x_v", none)
            mean, ci = rows.setdefault(name, ([], []))
            mean.append(np.nan if st["mean"] is None else st["mean"])
            lo, hi = (st["mean"], st["mean"]) if st["ci95"] is None else st["ci95"]
            ci.append((0.0, 0.0) if st["mean"] is None else (st["mean"] - lo, hi - st["mean"]))
            succ = c["metrics"].get("is_success", none)["mean"]
            success.setdefault(name, []).append(np.nan if succ is None else succ)
            summary.append({"v_d": v, "controller": name, "rmse_x_v": st,
                            "success": c["metrics"].get("is_success", none)})
        failed += len(table["errors"])
    _write(out, speeds, rows, success, summary, written, notes)
    return {"rows": summary, "failed": failed}


def _write(out: Path, speeds: list[float],
           rows: dict[str, tuple[list[float], list[tuple[float, float]]]],
           success: dict[str, list[float]], summary: list[dict[str, Any]],
           written: list[Path] | None, notes: list[str] | None) -> None:
    from crowrow_env.study.figures import speed_sweep

    def write(outputs: OutputSet) -> list[Path]:
        speed_sweep(np.asarray(speeds), {k: (np.asarray(m), np.asarray(c).T)
                                         for k, (m, c) in rows.items()},
                    outputs.out / "sweep.png",
                    success={k: np.asarray(v) for k, v in success.items()})
        outputs.add(outputs.out / "sweep.png")
        outputs.add(atomic_write_text(outputs.out / "sweep.json",
                                      json.dumps(summary, indent=2)))
        return outputs.written

    write_output_set(out, SWEEP_FILES, write, written=written, notes=notes)
