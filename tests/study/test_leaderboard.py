"""``crowrow leaderboard``: the config, the episode runner's determinism, ``--quick`` end
to end (every item of the md and the JSON: statistics, shared ranks, in/out marks, facts
per cell, provenance, run sets, both phases), the test-block guard on checkpoints.
The statistics and the ranking rule have their own tests (test_stats.py,
test_ranking.py); ``--add`` and the HTML page too (test_leaderboard_add.py,
test_leaderboard_html.py)."""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
from pathlib import Path

import jsonschema
import pytest
import yaml

from agents import SACFeatures
from crowrow_env.scenario import Scenario, ScenarioError, load_scenario
from crowrow_env.study.cli import main
from crowrow_env.study.errors import StudySetupError
from crowrow_env.study.leaderboard import (
    DEFAULT_CONFIG,
    LEADERBOARD_SCHEMA,
    METRIC_KEYS,
    LeaderboardConfigError,
    load_config,
    parse_config,
    plan_jobs,
)
from crowrow_env.study.runner import (
    EpisodeJob,
    LocalBackend,
    miscalibrate_override,
    run_job,
    run_jobs,
)

HAS_CAMERA_MODE = "miscalibrate" in {f.name for f in dataclasses.fields(Scenario)}


# ------------------------------------------------------------------ --quick end to end
@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("leaderboard")
    rc = main(["leaderboard", "--quick", "--miscalibrate", "belief", "--workers", "2",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    return out


def test_quick_writes_md_json_html_png(quick_run: Path) -> None:
    for name in ("leaderboard.md", "leaderboard.json", "leaderboard.png", "leaderboard.html"):
        assert (quick_run / name).stat().st_size > 0, name
    assert (quick_run / "leaderboard.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (quick_run / "leaderboard.md").read_text()
    assert "## Track `features`" in md and "## Track `pixels`" in md
    assert "Paired against RIBVS" in md and "RMSE x_v (px)" in md
    assert "Ranking: per scenario" in md and "include 0" in md  # the rule, stated


def test_quick_md_carries_the_facts_phases_marks_and_provenance(quick_run: Path) -> None:
    md = (quick_run / "leaderboard.md").read_text()
    table = json.loads((quick_run / "leaderboard.json").read_text())
    # provenance
    assert f"Commit {table['provenance']['commit']}" in md and "torch " in md
    # both phases, side by side
    assert "RMSE x_v ½ (px)" in md and "MAD ω ½ (rad/s)" in md
    # per cell: fields, runs, miscalibration (0 on nominal), the in/out mark
    assert "| rank | policy | runs | fields | in/out |" in md
    assert "miscalibration 0 (" in md and "miscalibration 0.2 (" in md
    n = SACFeatures.n_runs
    assert f"| SACFeatures † | {n} | 2 | in † |" in md  # trained on paper
    assert f"| SACFeatures | {n} | 2 | out |" in md  # not trained on nominal
    assert "| RIBVS | 1 | 2 | — |" in md  # an analytic policy is neither
    # an agent of one checkpoint is shown so, visibly
    from crowrow_env.study.leaderboard import leaderboard_markdown

    one = json.loads(json.dumps(table))
    pixels = one["policies"]["PPOPixels"]
    assert "(one run: n_runs = 1)" not in md and pixels["n_runs"] >= 3
    pixels["n_runs"], pixels["runs"] = 1, pixels["runs"][:1]
    assert "| PPOPixels | `agents:PPOPixels` | 1 (one run: n_runs = 1) |" \
        in leaderboard_markdown(one)
    assert "### Held-out scenarios only" in md
    assert "Wilson" in md and "rliable" in md and "Newcombe" in md


def test_quick_json_matches_its_schema_and_the_quick_plan(quick_run: Path) -> None:
    table = json.loads((quick_run / "leaderboard.json").read_text())
    jsonschema.validate(table, LEADERBOARD_SCHEMA)
    cfg = load_config()
    assert table["quick"] and table["n_seeds"] == cfg.quick_seeds == 2
    assert table["miscalibrate"] == "belief" and table["errors"] == []
    assert set(table["tracks"]) == {"features", "paper", "pixels", "field"}
    n_eps = 0
    for tname, track in table["tracks"].items():
        assert list(track["scenarios"]) == list(cfg.quick_scenarios[tname])
        key = "rows_completed" if tname == "field" else "rmse_x_v"  # its metric set's
        for cell in track["scenarios"].values():
            assert cell["duration"] == cfg.quick_overrides(tname)["duration"]
            assert cell["seeds"] == [1_000_500, 1_000_501]  # the test block
            for name, p in cell["policies"].items():
                n_eps += p["n_episodes"]
                runs = table["policies"][name]["n_runs"]  # a run set: every run on every field
                assert p["n_runs"] == runs and p["n_episodes"] == 2 * runs
                assert p["metrics"][key]["whole"]["n"] == 2 * runs
                assert (p["paired_vs_reference"] is None) == (name == track["reference"])
                assert sorted(e["seed"] for e in p["episodes"]) == sorted(cell["seeds"] * runs)
            assert sorted(p["rank"] for p in cell["policies"].values())[0] == 1
        assert {r["policy"] for r in track["overall"]} == set(
            next(iter(track["scenarios"].values()))["policies"])
    runs_of = {e["spec"]: e["n_runs"] for e in table["policies"].values()}
    planned = sum(len(cfg.quick_scenarios[t.name]) * sum(runs_of[p] for p in t.policies)
                  for t in cfg.tracks)
    assert n_eps == table["episodes"] == cfg.quick_seeds * planned


def _summaries(table: dict):
    for track in table["tracks"].values():
        for cell in track["scenarios"].values():
            for p in cell["policies"].values():
                for block in ("metrics", "paired_vs_reference", "improvement_vs_reference"):
                    for key, phases in (p[block] or {}).items():
                        for s in phases.values():
                            if s is not None:
                                yield key, block, s


def test_quick_intervals_are_lo_hi_inside_each_metrics_range(quick_run: Path) -> None:
    table = json.loads((quick_run / "leaderboard.json").read_text())
    seen = set()
    for key, block, s in _summaries(table):
        seen.add(s["statistic"])
        if s["ci95"] is None:
            continue
        lo, hi = s["ci95"]
        assert lo <= s["value"] <= hi, (key, block, s)
        if s["statistic"] in ("rate", "probability_of_improvement"):
            assert 0.0 <= lo and hi <= 1.0, (key, s)
        elif s["statistic"] == "rate_difference":
            assert -1.0 <= lo and hi <= 1.0 and 0.0 <= s["p_value"] <= 1.0
        elif s["statistic"] == "iqm":
            assert lo >= 0.0, (key, s)  # every continuous metric is >= 0
    assert seen == {"rate", "iqm", "mean_difference", "rate_difference",
                    "probability_of_improvement", "ratio"}  # ratio: the field track's
    paper = table["tracks"]["paper"]["scenarios"]["paper"]["policies"]
    assert paper["RIBVS"]["metrics"]["is_success"]["whole"]["statistic"] == "rate"
    assert paper["RIBVS"]["metrics"]["is_success"]["steady"] is None  # success: one phase
    assert paper["IBVS"]["metrics"]["rmse_x_v"]["steady"]["statistic"] == "iqm"
    assert paper["IBVS"]["metrics"]["rms_cross_track"]["steady"] is None


def test_quick_json_records_provenance_runs_and_distribution(quick_run: Path) -> None:
    table = json.loads((quick_run / "leaderboard.json").read_text())
    prov = table["provenance"]
    assert len(prov["commit"]) == 40 and len(prov["config_hash"]) == 64
    assert set(prov["versions"]) >= {"python", "gymnasium", "pybullet", "stable-baselines3",
                                     "torch"}
    sac = table["policies"]["SACFeatures"]
    assert sac["n_runs"] == SACFeatures.n_runs == len(sac["runs"])
    assert "paper" in sac["trained_on"] and "nominal" not in sac["trained_on"]
    for run, path in zip(sac["runs"], SACFeatures.checkpoints(), strict=True):
        zip_path = Path(__file__).resolve().parents[2] / run["checkpoint"]
        assert zip_path == path.resolve()
        assert run["sha256"] == hashlib.sha256(zip_path.read_bytes()).hexdigest()
    assert table["policies"]["RIBVS"]["runs"][0]["checkpoint"] is None
    feats = table["tracks"]["features"]
    assert feats["scenarios"]["paper"]["policies"]["SACFeatures"]["in_distribution"] is True
    assert feats["scenarios"]["nominal"]["policies"]["SACFeatures"]["in_distribution"] is False
    assert feats["scenarios"]["nominal"]["policies"]["RIBVS"]["in_distribution"] is None
    assert feats["scenarios"]["nominal"]["miscalibration"] == 0.0
    held = feats["aggregate"]["held_out"]
    assert held["SACFeatures"]["scenarios"] == ["nominal"]  # paper is in distribution
    assert held["RIBVS"]["scenarios"] == ["nominal", "paper"]
    assert feats["aggregate"]["all"]["SACFeatures"]["n_episodes"] == 4 * SACFeatures.n_runs


def test_schema_rejects_a_malformed_table(quick_run: Path) -> None:
    table = json.loads((quick_run / "leaderboard.json").read_text())
    bad = copy.deepcopy(table)
    del bad["tracks"]["features"]["scenarios"]["nominal"]["policies"]["UVC"]["metrics"][
        "mad_omega"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, LEADERBOARD_SCHEMA)
    bad = copy.deepcopy(table)
    bad["tracks"]["paper"]["scenarios"]["paper"]["policies"]["IBVS"]["metrics"]["rmse_x_v"][
        "whole"]["ci95"] = [1.0]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, LEADERBOARD_SCHEMA)
    bad = copy.deepcopy(table)
    del bad["provenance"]["versions"]["torch"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, LEADERBOARD_SCHEMA)


# ------------------------------------------------------------------ determinism
def test_same_policy_and_seeds_give_identical_metrics() -> None:
    kw = {"scenario": "paper", "scenario_overrides": {"duration": 1.0},
          "feature_source": "geometry", "dynamics": "pybullet"}
    jobs = [EpisodeJob("baselines:RIBVS", kw, s) for s in (1_000_000, 1_000_001)]
    serial = run_jobs(jobs, workers=1, progress=False)
    parallel = run_jobs(jobs, workers=2, progress=False)
    again = run_job(jobs[0])
    assert all(o.ok for o in serial + parallel)
    for s, p in zip(serial, parallel):
        assert s.job == p.job
        assert json.dumps(s.result.metrics) == json.dumps(p.result.metrics)
    assert json.dumps(again.result.metrics) == json.dumps(serial[0].result.metrics)
    assert serial[0].result.metrics != serial[1].result.metrics  # seeds do differ
    assert serial[0].cpu_s > 0 and serial[0].wall_s > 0


def _boom(env, **kwargs):  # noqa: ANN001, ANN202 - a policy factory that fails
    raise RuntimeError("boom")


def test_a_failing_episode_is_returned_not_raised_and_order_is_kept() -> None:
    kw = {"scenario": "nominal", "scenario_overrides": {"duration": 0.2},
          "dynamics": "kinematic"}
    jobs = [EpisodeJob("tests.study.test_leaderboard:_boom", kw, 1_000_000),
            EpisodeJob("baselines:UVC", kw, 1_000_000)]
    seen = []
    out = run_jobs(jobs, backend=LocalBackend(2), progress=False, on_error=seen.append)
    assert [o.job for o in out] == jobs
    assert not out[0].ok and "RuntimeError: boom" in out[0].error and seen == [out[0]]
    assert out[1].ok and out[1].result.steps == 20
    with pytest.raises(ValueError, match="workers"):
        LocalBackend(0)


def _thread_counts(item: int) -> tuple[str | None, int]:  # runs in a worker process
    import os

    import torch

    return os.environ.get("OMP_NUM_THREADS"), torch.get_num_threads()


def test_each_worker_process_runs_torch_on_one_thread() -> None:
    """Two workers with torch's default threads each cost twice a CNN episode's CPU time
    on 2 cores: the pool's workers are limited to one thread."""
    got = dict(LocalBackend(2).imap_unordered(_thread_counts, [0, 1]))
    assert got == {0: ("1", 1), 1: ("1", 1)}


# ------------------------------------------------------------------ config and setup
def test_the_shipped_config_has_the_four_tracks() -> None:
    cfg = load_config(DEFAULT_CONFIG)
    tracks = {t.name: t for t in cfg.tracks}
    assert cfg.seeds >= 10 and cfg.miscalibrate == "camera"
    assert list(tracks) == ["features", "paper", "pixels", "field"]  # field: the last
    assert tracks["field"].metrics == "field" and tracks["features"].metrics == "row"
    assert tracks["field"].scenarios == ("field", "field_gaps")
    assert tracks["field"].env == {"task": "field", "obs_type": "field_features",
                                   "feature_source": "geometry", "dynamics": "pybullet"}
    assert tracks["field"].reference == "baselines:RowSwitcher"
    assert set(tracks["features"].scenarios) >= {"paper", "nominal", "curved", "sparse",
                                                 "rough", "weedy", "fast"}
    assert tracks["features"].env == {"obs_type": "features", "feature_source": "geometry",
                                      "dynamics": "pybullet"}
    assert tracks["paper"].env["feature_source"] == "perception"
    assert tracks["paper"].env["image_size"] == (640, 480)
    assert tracks["paper"].scenarios == ("paper",)
    assert tracks["pixels"].env["obs_type"] == "rgb"
    assert "agents.pipeline:PerceptionRIBVS" in tracks["pixels"].policies
    assert tracks["features"].reference == "baselines:RIBVS"


def _cfg() -> dict:
    return yaml.safe_load(DEFAULT_CONFIG.read_text())


@pytest.mark.parametrize(("edit", "key"), [
    (lambda c: c.update(colour="red"), "colour"),
    (lambda c: c["tracks"]["features"].update(scenario=["paper"]), "tracks.features.scenario"),
    (lambda c: c["tracks"]["features"]["scenarios"].insert(1, "moon"),
     "tracks.features.scenarios[1]"),
    (lambda c: c["tracks"]["paper"]["policies"].insert(1, "baselines:NoSuch"),
     "tracks.paper.policies[1]"),
    (lambda c: c["tracks"]["paper"].update(reference="baselines:NoSuch"),
     "tracks.paper.reference"),
    (lambda c: c["tracks"]["pixels"]["env"].update(image_size=[160]),
     "tracks.pixels.env.image_size"),
    (lambda c: c["tracks"]["pixels"]["env"].update(fps=30), "tracks.pixels.env.fps"),
    (lambda c: c.update(seeds=0), "seeds"),
    (lambda c: c.update(miscalibrate="both"), "miscalibrate"),
    (lambda c: c["quick"]["scenarios"].update(paper=["nominal"]), "quick.scenarios.paper[0]"),
    (lambda c: c["quick"].update(duration=-1), "quick.duration"),
])
def test_a_bad_config_names_the_key(edit, key: str) -> None:  # noqa: ANN001
    cfg = _cfg()
    edit(cfg)
    with pytest.raises(LeaderboardConfigError, match=f"'{key}'".replace("[", r"\[")):
        parse_config(cfg)


def test_too_many_seeds_fails_before_any_episode() -> None:
    with pytest.raises(StudySetupError, match="test seeds"):
        plan_jobs(load_config(), n_seeds=5000, miscalibrate="belief")


def test_miscalibrate_modes() -> None:
    with pytest.raises(ValueError, match="miscalibrate"):
        miscalibrate_override("both")
    assert miscalibrate_override(None) == {}
    assert miscalibrate_override("camera") == {"miscalibrate": "camera"}
    belief = miscalibrate_override("belief")
    assert belief == ({"miscalibrate": "belief"} if HAS_CAMERA_MODE else {})
    if HAS_CAMERA_MODE:
        assert load_scenario("paper", {"miscalibrate": "camera"}).miscalibrate == "camera"
        jobs, _, _ = plan_jobs(load_config(), quick=True, miscalibrate="camera")
        assert all(j.env_kwargs["scenario_overrides"]["miscalibrate"] == "camera"
                   for j in jobs)
    else:  # the scenario names the key it does not know
        with pytest.raises(ScenarioError, match="'miscalibrate'"):
            load_scenario("paper", miscalibrate_override("camera"))
        with pytest.raises(StudySetupError, match="'miscalibrate'"):
            plan_jobs(load_config(), quick=True, miscalibrate="camera")
    jobs, cells, _ = plan_jobs(load_config(), quick=False, miscalibrate="belief")
    from crowrow_env.study.run_specs import expand_runs

    assert len(jobs) == sum(sum(len(expand_runs(p)) for p in t.policies) * len(t.scenarios)
                            * 10 for t in load_config().tracks)  # every run of a run set
    assert all(len(c["seeds"]) == 10 for c in cells.values())
    assert set(METRIC_KEYS) >= {"rmse_x_v", "mad_omega", "is_success", "plants_damaged"}


def test_cli_setup_errors_exit_2_before_any_episode(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.yaml"
    cfg = _cfg()
    cfg["tracks"]["features"]["policies"] = ["baselines:NoSuch"]
    bad.write_text(yaml.safe_dump(cfg))
    for argv in (["--config", str(bad)], ["--config", str(tmp_path / "missing.yaml")],
                 ["--seeds", "5000", "--miscalibrate", "belief"]):
        with pytest.raises(SystemExit) as exc:
            main(["leaderboard", *argv, "--out", str(tmp_path / "out"), "--no-progress"])
        assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "'tracks.features.policies[0]'" in err and "not found" in err and "test seeds" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["reproduce", "evaluate"])
def test_reproduce_and_evaluate_take_miscalibrate(command: str, tmp_path: Path) -> None:
    base = [command, "--seeds", "1", "--duration", "0.3", "--workers", "1",
            "--feature-source", "geometry", "--dynamics", "kinematic",
            "--policies", "baselines:UVC", "--out", str(tmp_path), "--no-progress"]
    assert main([*base, "--miscalibrate", "belief"]) == 0
    table = json.loads((tmp_path / "table1.json").read_text())
    assert table["miscalibrate"] == "belief"
    if HAS_CAMERA_MODE:
        assert main([*base, "--miscalibrate", "camera"]) == 0
        assert json.loads((tmp_path / "table1.json").read_text())["miscalibrate"] == "camera"
    else:
        with pytest.raises(SystemExit) as exc:
            main([*base, "--miscalibrate", "camera"])
        assert exc.value.code == 2
    with pytest.raises(SystemExit):
        main([*base, "--miscalibrate", "both"])
