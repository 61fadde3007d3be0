"""The leaderboard's ``field`` track: the field metric set end to end on a short field
(2 rows of 8 m, kinematic plant), its statistics, ranks and outputs, the config key,
the pooled ratio, and RMSE x_v in the rows."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from crowrow_env.env import CropRowEnv
from crowrow_env.study.config import LeaderboardConfigError, parse_config
from crowrow_env.study.field import field_metrics, field_summary, run_field
from crowrow_env.study.leaderboard import LEADERBOARD_SCHEMA, run_leaderboard
from crowrow_env.study.metric_sets import FIELD, METRIC_SETS, ROW, pooled_ratio

SHORT = {"duration": 25.0, "field": {"row_length": 8.0}, "coverage": {"rows": 2}}
STRAIGHT = "tests.study.test_field_track:Straight"


class Straight:
    """Never turns: drives a row and out of the field's far headland."""

    @classmethod
    def from_env(cls, env, **kwargs):  # noqa: ANN001,ANN206
        return cls()

    def predict(self, obs, state=None, episode_start=None, deterministic=True):  # noqa: ANN001,ANN201
        return np.zeros(1, np.float32), None


def _config(**track: object) -> dict:
    return {"seeds": 2, "miscalibrate": "camera",
            "tracks": {"field": {
                "description": "a short field", "metrics": "field",
                "env": {"task": "field", "obs_type": "field_features",
                        "feature_source": "geometry", "dynamics": "kinematic"},
                "scenarios": ["field", "field_gaps"],
                "policies": ["baselines:RowSwitcher", STRAIGHT],
                "reference": "baselines:RowSwitcher", **track}},
            "quick": {"seeds": 2, "duration": 3.0, "overrides": {"field": SHORT},
                      "scenarios": {"field": ["field", "field_gaps"]}}}


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("field_board")
    table = run_leaderboard(parse_config(_config()), quick=True, workers=1, out=out,
                            progress=False)
    return table, out


def test_the_field_track_ranks_on_the_field_metrics(board: tuple[dict, Path]) -> None:
    table, _ = board
    assert table["errors"] == [] and table["episodes"] == 8
    track = table["tracks"]["field"]
    assert track["metric_set"] == "field" and "rows completed" in track["ranking_rule"]
    assert [m["key"] for m in track["metrics"]] == list(FIELD.keys)
    for cell in track["scenarios"].values():
        assert cell["duration"] == 25.0
        sw, st = cell["policies"]["RowSwitcher"], cell["policies"][STRAIGHT.split(":")[1]]
        assert set(sw["metrics"]) == set(FIELD.keys)
        # the switcher covers both rows; Straight drives out of the far headland after
        # row 0 and is put back before row 1 (one intervention), which it then drives
        assert sw["metrics"]["rows_completed"]["whole"]["value"] == 2.0
        assert st["metrics"]["rows_completed"]["whole"]["value"] == 1.0
        cov = sw["metrics"]["covered"]["whole"]
        assert cov["statistic"] == "rate" and cov["value"] == 1.0 and cov["n"] == 2
        assert cov["ci95"][0] == pytest.approx(0.342, abs=1e-3)  # Wilson, 2 of 2
        assert st["metrics"]["covered"]["whole"]["value"] == 0.0
        assert sw["metrics"]["interventions"]["whole"]["value"] == 0.0
        assert st["metrics"]["interventions"]["whole"]["value"] == 1.0
        dbi = st["metrics"]["distance_between_interventions"]["whole"]
        eps = st["episodes"]
        assert dbi["statistic"] == "ratio"
        assert dbi["value"] == pytest.approx(sum(e["metrics"]["distance"] for e in eps) / 2)
        assert 16.0 < dbi["value"] < 40.0  # two 8 m rows and a run out of the headland
        assert sw["metrics"]["switch_time"]["whole"]["value"] > 3.0
        assert 0.0 <= sw["metrics"]["headland_overrun"]["whole"]["value"] < 1.0
        assert sw["metrics"]["damage_per_entry"]["whole"]["value"] == 0.0
        assert 0.0 < sw["metrics"]["rms_cross_track_in_row"]["whole"]["value"] < 0.1
        assert 0.0 < sw["metrics"]["rmse_x_v_in_row"]["whole"]["value"] < 20.0
        assert all(sw["metrics"][k]["steady"] is None for k in FIELD.keys)
        assert sw["rank"] == 1 and st["rank"] == 2 and "rows_completed" in st["why"]
        d = st["paired_vs_reference"]["rows_completed"]["whole"]
        assert d["statistic"] == "mean_difference" and d["value"] == -1.0
        assert st["paired_vs_reference"]["covered"]["whole"]["statistic"] == "rate_difference"
        assert set(st["improvement_vs_reference"]) == set(FIELD.improvement)
        assert set(eps[0]["metrics"]) == set(FIELD.keys + FIELD.extra)
    overall = {r["policy"]: r for r in track["overall"]}
    assert overall["RowSwitcher"]["rank"] == 1 and overall["Straight"]["rank"] == 2
    assert overall["RowSwitcher"]["success"] == 1.0  # fully covered, over both scenarios
    assert overall["RowSwitcher"]["primary"]["key"] == "rows_completed"
    assert overall["Straight"]["primary"]["value"] == 1.0


def test_the_field_track_in_the_json_md_and_html(board: tuple[dict, Path]) -> None:
    _, out = board
    table = json.loads((out / "leaderboard.json").read_text())
    jsonschema.validate(table, LEADERBOARD_SCHEMA)
    md = (out / "leaderboard.md").read_text()
    assert "## Track `field`" in md and "Ranking on this track: per scenario" in md
    assert "| rank | policy | runs | fully covered | rows completed | interventions |" in md
    for header in ("distance between interventions (m)", "time per switch (s)",
                   "headland overrun, max (m)", "plants damaged per entry (plants)",
                   "RMS cross-track in rows (m)", "RMSE x_v in rows (px)",
                   "P(rows completed better than ref)"):
        assert header in md, header
    assert "| 1 | RowSwitcher | 1 | 1 [0.51, 1] | 2 [2, 2] | 0 [0, 0] |" in md
    page = (out / "leaderboard.html").read_text()
    assert 'data-track="field"' in page and "fully covered" in page
    assert "RMSE x_v in rows (px)" in page and "RMSE x_v ½" not in page.split(
        'data-track="field"')[1]
    assert (out / "leaderboard.png").read_bytes()[:4] == b"\x89PNG"


def test_a_track_names_a_known_metric_set() -> None:
    with pytest.raises(LeaderboardConfigError, match=r"'tracks\.field\.metrics': 'nope' is "
                                                     r"not a metric set"):
        parse_config(_config(metrics="nope"))
    bad = _config()
    bad["quick"]["overrides"] = {"field": {"duration": 3.0}}  # the rows do not fit
    with pytest.raises(LeaderboardConfigError, match=r"'quick\.overrides\.field'"):
        parse_config(bad)
    assert parse_config(_config()).tracks[0].metrics == "field"
    assert set(METRIC_SETS) == {"row", "field"} and ROW.rank[0] == ("is_success", "higher")


def test_the_pooled_ratio_and_its_interval() -> None:
    s = pooled_ratio({"a": [100.0, 50.0], "b": [30.0]}, {"a": [2.0, 0.0], "b": [1.0]})
    assert s.statistic == "ratio" and s.value == pytest.approx(180.0 / 3.0) and s.n == 3
    assert s.lo <= s.value <= s.hi and s.hi > s.lo
    assert pooled_ratio({"a": [40.0]}, {"a": [0.0]}).value == 40.0  # none: the distance
    assert pooled_ratio({"a": []}, {"a": []}).value is None


@pytest.mark.parametrize("offset", [0.0, 0.1])
def test_rmse_x_v_in_the_rows_is_in_image_pixels(offset: float) -> None:
    """On the row, x_v is 0 px; 0.1 m beside it, the row's image is off the centre by
    several pixels, while the cross-track error is 0.1 m."""
    still = {"start": {"y": offset, "jitter_y": 0.0, "jitter_theta": 0.0},
             "lag": [0.0, 0.0], "miscalibration": 0.0, "noise": {"px": 0.0, "rad": 0.0},
             **SHORT}
    env = CropRowEnv(scenario="field", task="field", obs_type="field_features",
                     dynamics="kinematic", scenario_overrides=still)
    run = run_field(env, Straight(), 99_000, max_interventions=0)
    env.close()
    s, m = field_summary([run]), field_metrics(run)
    assert s["rmse_x_v_in_row"] == m["rmse_x_v_in_row"] and run.x_v_n > 100
    if offset == 0.0:
        assert m["rmse_x_v_in_row"] < 0.5 and m["rms_cross_track_in_row"] < 1e-3
    else:
        assert m["rmse_x_v_in_row"] > 5.0
        assert m["rms_cross_track_in_row"] == pytest.approx(0.1, abs=0.01)
    assert math.isfinite(m["rmse_x_v_in_row"])


@pytest.mark.parametrize(("argv", "expect"), [
    (["--scenario", "nominal"], "--scenario 'nominal': has no layout and coverage blocks"),
    (["--scenario", "moon"], "--scenario 'moon': unknown scenario"),
    (["--seeds", "validation:x"], "--seeds 'validation:x': must be BLOCK:N"),
    (["--seeds", "moon:2"], "--seeds 'moon:2': seed block must be one of"),
    (["--seeds", "validation:1001"], "--seeds 'validation:1001': only 1000 validation"),
    (["--policy", "nope:X"], "--policy 'nope:X': policy spec 'nope:X'"),
    (["--feature-source", "banana"], "--feature-source 'banana': not one of"),
])
def test_crowrow_field_bad_input_is_one_line_and_exit_2(
        argv: list[str], expect: str, capsys: pytest.CaptureFixture[str]) -> None:
    from crowrow_env.study.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["field", *argv, "--out", "/nonexistent/never-written"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("crowrow field: error: ")
    assert expect in err, err


def test_the_study_table_has_rmse_x_v_in_pixels() -> None:
    from crowrow_env.study.field import table

    run = run_field(CropRowEnv(scenario="field", task="field", obs_type="field_features",
                               dynamics="kinematic", scenario_overrides=SHORT),
                    "baselines:RowSwitcher", 99_001)
    text = table(field_summary([run]))
    head, _, row = text.splitlines()
    cols = [c.strip() for c in head.strip("|").split("|")]
    vals = [c.strip() for c in row.strip("|").split("|")]
    assert "RMSE x_v in rows (px)" in cols and "RMS cross-track in rows (m)" in cols
    px = float(vals[cols.index("RMSE x_v in rows (px)")])
    assert px == pytest.approx(field_summary([run])["rmse_x_v_in_row"], rel=1e-3) and px > 0
