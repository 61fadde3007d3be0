"""``crowrow leaderboard --reference-cache DIR``: the analytic entries' episodes are read
back on a later run with the same code, libraries, env kwargs and seeds, giving the
same tables; a change to the code misses; learned entries and outside policies are never
cached; a cache that is a file is one line and exit 2; a broken line is ignored."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from crowrow_env.study import episode_cache
from crowrow_env.study.cli import main
from crowrow_env.study.episode_cache import _skipped, fingerprint_of, is_reference
from tests.study.test_leaderboard_add import BOARD  # a kinematic board of 2 baselines


def _run(cfg: Path, out: Path, cache: Path) -> dict:
    assert main(["leaderboard", "--config", str(cfg), "--quick", "--workers", "1",
                 "--no-progress", "--out", str(out), "--reference-cache", str(cache)]) == 0
    return json.loads((out / "leaderboard.json").read_text())


def _cells(table: dict) -> dict:
    pol = table["tracks"]["mine"]["scenarios"]["nominal"]["policies"]
    return {n: ([e["metrics"] for e in p["episodes"]], p["metrics"]) for n, p in pol.items()}


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict]:
    tmp = tmp_path_factory.mktemp("cache")
    cfg = tmp / "board.yaml"
    cfg.write_text(yaml.safe_dump(BOARD))
    first = _run(cfg, tmp / "first", tmp / "cache")
    return cfg, tmp / "cache", first


def test_a_second_run_reads_the_analytic_episodes_back_and_gives_the_same_tables(
        board: tuple[Path, Path, dict], tmp_path: Path) -> None:
    cfg, cache, first = board
    assert first["reference_cache"]["hits"] == 0 and first["reference_cache"]["stored"] == 4
    assert len((cache / "episodes.jsonl").read_text().splitlines()) == 4
    second = _run(cfg, tmp_path / "second", cache)
    facts = second["reference_cache"]
    assert facts["hits"] == 4 and facts["stored"] == 0
    assert facts["code_fingerprint"] == first["reference_cache"]["code_fingerprint"]
    assert _cells(second) == _cells(first)
    md = (tmp_path / "second" / "leaderboard.md").read_text()
    assert "4 analytic episodes read from the reference cache" in md
    # the cached episodes are journalled like run ones, so --resume finds them
    journal = (tmp_path / "second" / "leaderboard.journal.jsonl").read_text().splitlines()
    assert len(journal) == 1 + 4


def test_a_change_to_the_code_misses_the_cache(board: tuple[Path, Path, dict],
                                               tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    cfg, cache, first = board
    monkeypatch.setattr(episode_cache, "code_fingerprint", lambda: "0" * 64)
    third = _run(cfg, tmp_path / "third", cache)
    assert third["reference_cache"]["hits"] == 0 and third["reference_cache"]["stored"] == 4
    assert _cells(third) == _cells(first)  # run again, the same numbers


def test_a_broken_line_is_ignored_and_its_episode_runs_again(
        board: tuple[Path, Path, dict], tmp_path: Path) -> None:
    cfg, cache, first = board
    mine = tmp_path / "cache"
    lines = (cache / "episodes.jsonl").read_text().splitlines()[:4]
    mine.mkdir()
    (mine / "episodes.jsonl").write_text("\n".join([lines[0][:40], *lines[1:]]) + "\n")
    table = _run(cfg, tmp_path / "out", mine)
    assert table["reference_cache"]["hits"] == 3 and table["reference_cache"]["stored"] == 1
    assert _cells(table) == _cells(first)


def test_the_fingerprint_covers_the_episode_code_and_not_the_reporting(
        tmp_path: Path) -> None:
    pkg = tmp_path / "crowrow_env"
    for rel in ("sim/world.py", "study/stats.py", "study/metrics.py", "study/new_module.py"):
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text("x = 1\n")

    def fp() -> str:
        return fingerprint_of([("crowrow_env", pkg)], _skipped)

    base = fp()
    (pkg / "study" / "stats.py").write_text("x = 2\n")  # reporting only
    assert fp() == base
    for rel in ("sim/world.py", "study/metrics.py", "study/new_module.py"):
        (pkg / rel).write_text("x = 3\n")
        changed = fp()
        assert changed != base, rel
        base = changed


def test_only_the_projects_analytic_policies_are_cached() -> None:
    assert is_reference("baselines:RIBVS")
    assert is_reference("agents.pipeline:PerceptionRIBVS")
    assert is_reference("baselines:RowSwitcher")
    assert not is_reference("agents:PPOGeneralist[0]")  # a checkpoint
    assert not is_reference("tests.reliability_policies:slow_uvc")  # code not fingerprinted


def test_a_cache_that_is_a_file_is_one_line_and_exit_2(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    cfg = tmp_path / "board.yaml"
    cfg.write_text(yaml.safe_dump(BOARD))
    (tmp_path / "file").write_text("x")
    with pytest.raises(SystemExit) as stop:
        main(["leaderboard", "--config", str(cfg), "--quick", "--workers", "1",
              "--no-progress", "--out", str(tmp_path / "out"),
              "--reference-cache", str(tmp_path / "file")])
    err = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and len(err) == 1
    assert "--reference-cache" in err[0] and "not a folder" in err[0]
    assert not (tmp_path / "out" / "leaderboard.journal.jsonl").exists()
