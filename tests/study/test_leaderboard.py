"""``crowrow leaderboard``: the config, the ranking rule, the bootstrap and paired
statistics, the episode runner's determinism, and ``--quick`` end to end."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml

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
    rank_overall,
    rank_scenario,
)
from crowrow_env.study.runner import (
    EpisodeJob,
    LocalBackend,
    miscalibrate_override,
    run_job,
    run_jobs,
)
from crowrow_env.study.stats import bootstrap_mean, paired_difference

HAS_CAMERA_MODE = "miscalibrate" in {f.name for f in dataclasses.fields(Scenario)}


# ------------------------------------------------------------------ --quick end to end
@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("leaderboard")
    rc = main(["leaderboard", "--quick", "--miscalibrate", "belief", "--workers", "2",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    return out


def test_quick_writes_md_json_png(quick_run: Path) -> None:
    for name in ("leaderboard.md", "leaderboard.json", "leaderboard.png"):
        assert (quick_run / name).stat().st_size > 0, name
    assert (quick_run / "leaderboard.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (quick_run / "leaderboard.md").read_text()
    assert "## Track `features`" in md and "## Track `pixels`" in md
    assert "Paired differences, policy − RIBVS" in md and "RMSE x_v (px)" in md


def test_quick_json_matches_its_schema_and_the_quick_plan(quick_run: Path) -> None:
    table = json.loads((quick_run / "leaderboard.json").read_text())
    jsonschema.validate(table, LEADERBOARD_SCHEMA)
    cfg = load_config()
    assert table["quick"] and table["n_seeds"] == cfg.quick_seeds == 2
    assert table["miscalibrate"] == "belief" and table["errors"] == []
    assert set(table["tracks"]) == {"features", "paper", "pixels"}
    n_eps = 0
    for tname, track in table["tracks"].items():
        assert list(track["scenarios"]) == list(cfg.quick_scenarios[tname])
        for cell in track["scenarios"].values():
            assert cell["duration"] == cfg.quick_duration
            assert cell["seeds"] == [1_000_500, 1_000_501]  # the test block
            for name, p in cell["policies"].items():
                n_eps += p["n_episodes"]
                assert p["n_episodes"] == 2 and p["metrics"]["rmse_x_v"]["n"] == 2
                assert (p["paired_vs_reference"] is None) == (name == track["reference"])
                assert [e["seed"] for e in p["episodes"]] == cell["seeds"]
            assert sorted(p["rank"] for p in cell["policies"].values())[0] == 1
        assert {r["policy"] for r in track["overall"]} == set(
            next(iter(track["scenarios"].values()))["policies"])
    planned = sum(len(cfg.quick_scenarios[t.name]) * len(t.policies) for t in cfg.tracks)
    assert n_eps == table["episodes"] == cfg.quick_seeds * planned


def test_schema_rejects_a_malformed_table(quick_run: Path) -> None:
    table = json.loads((quick_run / "leaderboard.json").read_text())
    bad = copy.deepcopy(table)
    del bad["tracks"]["features"]["scenarios"]["nominal"]["policies"]["UVC"]["metrics"][
        "mad_omega"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, LEADERBOARD_SCHEMA)
    bad = copy.deepcopy(table)
    bad["tracks"]["paper"]["scenarios"]["paper"]["policies"]["IBVS"]["metrics"]["rmse_x_v"][
        "ci95"] = [1.0]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, LEADERBOARD_SCHEMA)


# ------------------------------------------------------------------ the ranking rule
def _stats(success: float | None, rmse: float | None, mad: float | None) -> dict:
    return {"is_success": {"mean": success}, "rmse_x_v": {"mean": rmse},
            "mad_omega": {"mean": mad}}


def test_rank_scenario_orders_by_success_then_rmse_then_mad() -> None:
    table = {
        "A": _stats(1.0, 30.0, 0.05),
        "B": _stats(1.0, 20.0, 0.09),
        "C": _stats(0.5, 5.0, 0.01),    # best RMSE, but fails half the seeds
        "D": _stats(1.0, 20.0, 0.09),   # ties B on all three
        "E": _stats(1.0, 30.0, 0.04),   # ties A on success and RMSE, lower MAD
        "F": _stats(None, None, None),  # no finished episode: last
    }
    assert rank_scenario(table) == {"B": 1, "D": 1, "E": 3, "A": 4, "C": 5, "F": 6}


def test_rank_overall_is_the_mean_success_then_the_mean_rank() -> None:
    ranks = {"s1": {"A": 1, "B": 2, "C": 3}, "s2": {"A": 3, "B": 2, "C": 1},
             "s3": {"A": 2, "B": 2, "C": 2}}
    success = {"s1": {"A": 1.0, "B": 1.0, "C": 0.4},
               "s2": {"A": 0.6, "B": 0.9, "C": 1.0},
               "s3": {"A": 1.0, "B": 1.0, "C": 1.0}}
    rows = rank_overall(ranks, success)  # all mean ranks 2: mean success decides
    assert [r["policy"] for r in rows] == ["B", "A", "C"]
    assert [r["rank"] for r in rows] == [1, 2, 3]
    assert rows[0]["mean_rank"] == 2.0 and rows[0]["mean_success"] == pytest.approx(29 / 30)
    # a better mean rank does not beat a higher success rate: precise on the easy field
    # (A ranks 1 on s1) but losing the row on s2 ranks below following both (B)
    rows = rank_overall({"s1": {"A": 1, "B": 2}, "s2": {"A": 2, "B": 1}, "s3": {"A": 1, "B": 2}},
                        {"s1": {"A": 1.0, "B": 1.0}, "s2": {"A": 0.5, "B": 1.0},
                         "s3": {"A": 1.0, "B": 1.0}})
    assert [(r["policy"], r["rank"]) for r in rows] == [("B", 1), ("A", 2)]
    assert rows[1]["mean_rank"] < rows[0]["mean_rank"]
    # equal success: the mean per-scenario rank decides
    rows = rank_overall({"s1": {"A": 1, "B": 3}, "s2": {"A": 1, "B": 1}},
                        {"s1": {"A": 1.0, "B": 1.0}, "s2": {"A": 1.0, "B": 1.0}})
    assert [(r["policy"], r["rank"], r["mean_rank"]) for r in rows] == [("A", 1, 1.0),
                                                                          ("B", 2, 2.0)]


# ------------------------------------------------------------------ statistics
def test_bootstrap_ci_contains_the_mean_and_shrinks_with_n() -> None:
    rng = np.random.default_rng(3)
    widths = []
    for n in (10, 40, 160):
        x = rng.normal(5.0, 2.0, n)
        iv = bootstrap_mean(x)
        assert iv.n == n and iv.mean == pytest.approx(x.mean())
        assert iv.lo < iv.mean < iv.hi
        widths.append(iv.hi - iv.lo)
    assert widths[0] > 1.6 * widths[1] > 1.6 * 1.6 * widths[2]  # ~ 1 / sqrt(n): 2x per 4x n
    assert bootstrap_mean(x) == bootstrap_mean(list(x))  # fixed generator: reproducible


def test_bootstrap_edge_cases() -> None:
    assert bootstrap_mean([1.0] * 10).as_dict() == {"mean": 1.0, "ci95": [1.0, 1.0], "n": 10}
    iv = bootstrap_mean([1.0] * 9 + [0.0])  # a success rate of 9 of 10
    assert iv.mean == pytest.approx(0.9) and iv.lo < 0.9 <= iv.hi <= 1.0
    assert bootstrap_mean([2.0, math.nan, math.inf]).as_dict() == {"mean": 2.0, "ci95": None,
                                                                    "n": 1}
    assert bootstrap_mean([]).as_dict() == {"mean": None, "ci95": None, "n": 0}
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_mean([1.0, 2.0], confidence=95)


def test_paired_difference_removes_the_seeds_difficulty() -> None:
    rng = np.random.default_rng(0)
    seeds = range(100, 112)
    hard = {s: float(rng.uniform(10, 100)) for s in seeds}  # per-seed difficulty
    b = {s: hard[s] for s in seeds}
    a = {s: hard[s] + 2.0 + float(rng.normal(0, 0.3)) for s in seeds}
    d = paired_difference(a, b)
    assert d.n == 12 and d.mean == pytest.approx(np.mean([a[s] - b[s] for s in seeds]))
    assert 0.0 < d.lo < 2.0 < d.hi < 3.0  # excludes 0, contains the true shift
    ia, ib = bootstrap_mean(list(a.values())), bootstrap_mean(list(b.values()))
    assert ia.lo < ib.hi  # unpaired, the two intervals overlap: no difference seen
    a[999], b[100] = 5.0, math.nan  # a seed only in a, a NaN in b: both left out
    assert paired_difference(a, b).n == 11
    assert paired_difference({1: 3.0, 2: 5.0}, {1: 1.0, 2: 3.0}).as_dict() == {
        "mean": 2.0, "ci95": [2.0, 2.0], "n": 2}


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
def test_the_shipped_config_has_the_three_tracks() -> None:
    cfg = load_config(DEFAULT_CONFIG)
    tracks = {t.name: t for t in cfg.tracks}
    assert cfg.seeds >= 10 and cfg.miscalibrate == "camera"
    assert set(tracks) == {"features", "paper", "pixels"}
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
        jobs, _ = plan_jobs(load_config(), quick=True, miscalibrate="camera")
        assert all(j.env_kwargs["scenario_overrides"]["miscalibrate"] == "camera"
                   for j in jobs)
    else:  # the scenario names the key it does not know
        with pytest.raises(ScenarioError, match="'miscalibrate'"):
            load_scenario("paper", miscalibrate_override("camera"))
        with pytest.raises(StudySetupError, match="'miscalibrate'"):
            plan_jobs(load_config(), quick=True, miscalibrate="camera")
    jobs, cells = plan_jobs(load_config(), quick=False, miscalibrate="belief")
    assert len(jobs) == sum(len(t.policies) * len(t.scenarios) * 10
                            for t in load_config().tracks)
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


def test_summarise_records_a_failure_and_keeps_the_other_episodes() -> None:
    from crowrow_env.study.evaluation import EpisodeResult
    from crowrow_env.study.leaderboard import RANKING_RULE, summarise
    from crowrow_env.study.runner import EpisodeOutcome

    cfg = parse_config({"seeds": 3, "tracks": {"t": {
        "env": {"dynamics": "kinematic"}, "scenarios": ["nominal"],
        "policies": ["baselines:RIBVS", "baselines:UVC"], "reference": "baselines:RIBVS"}}})
    seeds = [1_000_000, 1_000_001, 1_000_002]
    cells = {("t", "nominal"): {"seeds": seeds, "v_d": 1.5, "duration": 60.0,
                                "miscalibration": 0.0, "env_kwargs": {}}}

    def metrics(rmse: float, success: float) -> dict[str, float]:
        m = dict.fromkeys(METRIC_KEYS, 1.0)
        m.update(rmse_x_v=rmse, is_success=success)
        return m

    outcomes = []
    for i, s in enumerate(seeds):
        job = EpisodeJob("baselines:RIBVS", {}, s, tag=("t", "nominal"))
        outcomes.append(EpisodeOutcome(job, EpisodeResult(s, metrics(10.0 + i, 1.0), {}),
                                       cpu_s=1.0))
        job = EpisodeJob("baselines:UVC", {}, s, tag=("t", "nominal"))
        if s == seeds[1]:
            outcomes.append(EpisodeOutcome(job, None, "RuntimeError: boom\n..."))
        else:
            outcomes.append(EpisodeOutcome(job, EpisodeResult(s, metrics(5.0 + i, 1.0), {}),
                                           cpu_s=1.0))
    out = summarise(cfg, cells, outcomes)
    (err,) = out["errors"]
    assert (err["spec"], err["seed"], err["track"]) == ("baselines:UVC", seeds[1], "t")
    cell = out["tracks"]["t"]["scenarios"]["nominal"]
    uvc, ribvs = cell["policies"]["UVC"], cell["policies"]["RIBVS"]
    assert uvc["n_episodes"] == 2 and ribvs["n_episodes"] == 3
    assert uvc["metrics"]["rmse_x_v"]["mean"] == pytest.approx(6.0)  # seeds 0 and 2
    d = uvc["paired_vs_reference"]["rmse_x_v"]  # paired on the 2 common seeds only
    assert d == {"mean": -5.0, "ci95": [-5.0, -5.0], "n": 2}
    assert ribvs["paired_vs_reference"] is None
    assert cell["ranking"] == ["UVC", "RIBVS"] and (uvc["rank"], ribvs["rank"]) == (1, 2)
    assert [r["policy"] for r in out["tracks"]["t"]["overall"]] == ["UVC", "RIBVS"]
    table = {"schema": "crowrow.leaderboard/1", "quick": False, "miscalibrate": "belief",
             "n_seeds": 3, "workers": 1, "episodes": 6, "elapsed_s": 1.0,
             "episode_cpu_s": 5.0, "ranking_rule": RANKING_RULE, "metrics": [], **out}
    jsonschema.validate(table, LEADERBOARD_SCHEMA)
