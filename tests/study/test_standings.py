"""The leaderboard's standings from episode outcomes: a failure is recorded and the other
episodes kept, a run set expands to its runs and aggregates runs x fields, and a
checkpoint selected on test seeds is refused."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import pytest
import yaml

from crowrow_env.scenario import Scenario
from crowrow_env.study.cli import main
from crowrow_env.study.leaderboard import (
    METRIC_KEYS,
    load_config,
    parse_config,
    plan_jobs,
)
from crowrow_env.study.runner import (
    EpisodeJob,
)

HAS_CAMERA_MODE = "miscalibrate" in {f.name for f in dataclasses.fields(Scenario)}


def _metrics(rmse: float, success: float) -> dict[str, float]:
    m = dict.fromkeys(METRIC_KEYS, 1.0)
    m.update(rmse_x_v=rmse, is_success=success, steady_rmse_x_v=rmse / 2)
    return m


def _outcome(spec: str, entry: str, run: int, seed: int, metrics: dict | None):
    from crowrow_env.study.evaluation import EpisodeResult
    from crowrow_env.study.runner import EpisodeOutcome

    job = EpisodeJob(spec, {}, seed, tag=("t", "nominal", entry, str(run)))
    if metrics is None:
        return EpisodeOutcome(job, None, "RuntimeError: boom\n...")
    return EpisodeOutcome(job, EpisodeResult(seed, metrics, {}), cpu_s=1.0)


SEEDS = [1_000_500, 1_000_501, 1_000_502]
CELLS = {("t", "nominal"): {"seeds": SEEDS, "v_d": 1.5, "duration": 60.0,
                            "miscalibration": 0.0, "env_kwargs": {}}}


def test_summarise_records_a_failure_and_keeps_the_other_episodes() -> None:
    from crowrow_env.study.leaderboard import summarise

    cfg = parse_config({"seeds": 3, "tracks": {"t": {
        "env": {"dynamics": "kinematic"}, "scenarios": ["nominal"],
        "policies": ["baselines:RIBVS", "baselines:UVC"], "reference": "baselines:RIBVS"}}})
    outcomes = []
    for i, s in enumerate(SEEDS):
        outcomes.append(_outcome("baselines:RIBVS", "baselines:RIBVS", 0, s,
                                 _metrics(10.0 + i, 1.0)))
        outcomes.append(_outcome("baselines:UVC", "baselines:UVC", 0, s,
                                 None if s == SEEDS[1] else _metrics(5.0 + i, 1.0)))
    out = summarise(cfg, CELLS, outcomes)
    (err,) = out["errors"]
    assert (err["spec"], err["seed"], err["track"]) == ("baselines:UVC", SEEDS[1], "t")
    cell = out["tracks"]["t"]["scenarios"]["nominal"]
    uvc, ribvs = cell["policies"]["UVC"], cell["policies"]["RIBVS"]
    assert uvc["n_episodes"] == 2 and ribvs["n_episodes"] == 3
    assert uvc["metrics"]["rmse_x_v"]["whole"]["value"] == pytest.approx(6.0)  # seeds 0, 2
    assert uvc["metrics"]["rmse_x_v"]["steady"]["value"] == pytest.approx(3.0)
    d = uvc["paired_vs_reference"]["rmse_x_v"]["whole"]  # on the 2 common seeds only
    assert d == {"statistic": "mean_difference", "value": -5.0, "ci95": [-5.0, -5.0], "n": 2}
    assert uvc["improvement_vs_reference"]["rmse_x_v"]["whole"]["value"] == 1.0
    assert ribvs["paired_vs_reference"] is None
    assert cell["ranking"] == ["UVC", "RIBVS"] and (uvc["rank"], ribvs["rank"]) == (1, 2)
    assert [r["policy"] for r in out["tracks"]["t"]["overall"]] == ["UVC", "RIBVS"]


class TwoRuns:
    """A run set of two 'runs' (here two analytic laws), as a LearnedPolicy subclass
    exposes its training runs."""

    n_runs = 2

    @classmethod
    def run_specs(cls) -> list[str]:
        return ["baselines:RIBVS", "baselines:UVC"]

    @classmethod
    def from_env(cls, env, **kwargs):  # noqa: ANN001, ANN206
        raise AssertionError("a run set is expanded, never built itself")


def test_a_run_set_expands_to_its_runs_and_aggregates_runs_by_fields() -> None:
    from crowrow_env.study.leaderboard import summarise

    cfg = parse_config({"seeds": 3, "tracks": {"t": {
        "env": {"dynamics": "kinematic"}, "scenarios": ["nominal"],
        "policies": ["baselines:RIBVS", "tests.study.test_standings:TwoRuns"],
        "reference": "baselines:RIBVS"}}})
    jobs, _, entries = plan_jobs(cfg, n_seeds=3, miscalibrate="belief")
    runs = [j for j in jobs if j.tag[2] == "tests.study.test_standings:TwoRuns"]
    assert [(j.spec, j.tag[3]) for j in runs] == [("baselines:RIBVS", "0")] * 3 + [
        ("baselines:UVC", "1")] * 3
    assert entries["tests.study.test_standings:TwoRuns"]["n_runs"] == 2
    outcomes = [_outcome("baselines:RIBVS", "baselines:RIBVS", 0, s, _metrics(10.0, 1.0))
                for s in SEEDS]
    outcomes += [_outcome(j.spec, j.tag[2], int(j.tag[3]), j.seed,
                          _metrics(8.0 + int(j.tag[3]), 1.0)) for j in runs]
    out = summarise(cfg, CELLS, outcomes, entries)
    p = out["tracks"]["t"]["scenarios"]["nominal"]["policies"]["TwoRuns"]
    assert (p["n_runs"], p["n_fields"], p["n_episodes"]) == (2, 3, 6)
    assert p["metrics"]["rmse_x_v"]["whole"]["n"] == 6  # runs x fields
    assert p["metrics"]["rmse_x_v"]["whole"]["value"] == pytest.approx(8.5)
    assert p["paired_vs_reference"]["rmse_x_v"]["whole"]["n"] == 6  # each run, paired
    assert out["policies"]["TwoRuns"]["n_runs"] == 2


class Peeked:
    """A learned policy whose checkpoint was selected on test-block seeds."""

    default_checkpoint: Path | None = None

    @classmethod
    def from_env(cls, env, **kwargs):  # noqa: ANN001, ANN206
        raise AssertionError("refused before any episode")


@pytest.mark.parametrize(("seeds", "refused"), [
    ([1_000_500, 1_000_501], True), ([[1_000_400, 1_000_600]], True),
    ([99_000, 99_009], False), ([[99_000, 99_999]], False)])
def test_a_checkpoint_selected_on_test_seeds_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture, seeds: list, refused: bool) -> None:
    ckpt = tmp_path / "peeked.zip"
    ckpt.write_bytes(b"not a real model")
    ckpt.with_suffix(".json").write_text(json.dumps(
        {"selection_seeds": seeds, "selection_rule": "best mean reward",
         "trained_on": ["paper"]}))
    Peeked.default_checkpoint = ckpt
    cfg = tmp_path / "board.yaml"
    cfg.write_text(yaml.safe_dump({"seeds": 2, "tracks": {"t": {
        "env": {"dynamics": "kinematic"}, "scenarios": ["nominal"],
        "policies": ["baselines:RIBVS", "tests.study.test_standings:Peeked"]}}}))
    if not refused:
        _, _, entries = plan_jobs(load_config(cfg), n_seeds=2)
        (run,) = entries["tests.study.test_standings:Peeked"]["runs"]
        assert run["selection_seeds"] == seeds and run["trained_on"] == ["paper"]
        assert run["sha256"] == hashlib.sha256(b"not a real model").hexdigest()
        return
    with pytest.raises(SystemExit) as exc:
        main(["leaderboard", "--config", str(cfg), "--out", str(tmp_path / "out"),
              "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "test block 1000500-1000999" in err[0]
    assert "select on validation seeds" in err[0]
    assert not (tmp_path / "out").exists()


def test_the_statistics_over_two_processes_are_the_ones_of_one(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from crowrow_env.study import standings
    from crowrow_env.study.leaderboard import summarise

    cfg = parse_config({"seeds": 3, "tracks": {"t": {
        "env": {"dynamics": "kinematic"}, "scenarios": ["nominal"],
        "policies": ["baselines:RIBVS", "baselines:UVC"], "reference": "baselines:RIBVS"}}})
    outcomes = [_outcome(spec, spec, 0, s, _metrics(10.0 + 3 * i + j, float(j != 1)))
                for i, spec in enumerate(["baselines:RIBVS", "baselines:UVC"])
                for j, s in enumerate(SEEDS)]
    one = summarise(cfg, CELLS, outcomes, workers=1)
    ran = []
    real = standings._map_tasks
    monkeypatch.setattr(standings, "_map_tasks",
                        lambda tasks, workers: ran.append(workers) or real(tasks, workers))
    monkeypatch.setattr(standings, "POOL_FROM_EPISODES", 0)
    two = summarise(cfg, CELLS, outcomes, workers=2)
    assert ran == [2]
    assert json.dumps(two, sort_keys=True) == json.dumps(one, sort_keys=True)
