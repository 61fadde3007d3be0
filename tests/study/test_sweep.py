"""``crowrow sweep``'s logic (crowrow_env/study/sweep.py), apart from the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from crowrow_env.study.errors import StudySetupError
from crowrow_env.study.sweep import SWEEP_FILES, run_sweep

CHEAP = dict(policies=("baselines:RIBVS",), scenario="nominal", n_seeds=1, duration=0.3,
             feature_source="geometry", dynamics="kinematic", workers=1, progress=False)


def test_an_unwritable_out_fails_before_any_episode(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(StudySetupError, match="file"):
        run_sweep([1.0], out=blocker / "sub", **CHEAP)


def test_run_sweep_writes_one_row_per_speed_and_policy(tmp_path: Path) -> None:
    written: list[Path] = []
    result = run_sweep([1.0, 2.0], out=tmp_path, written=written, **CHEAP)
    assert result["failed"] == 0
    assert [(r["v_d"], r["controller"]) for r in result["rows"]] == [(1.0, "RIBVS"),
                                                                     (2.0, "RIBVS")]
    assert sorted(p.name for p in written) == sorted(SWEEP_FILES)
    assert json.loads((tmp_path / "sweep.json").read_text()) == result["rows"]
