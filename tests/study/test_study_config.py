"""The leaderboard's config (crowrow_env/study/config.py) on the one loader, and the
config-level bad input of ``crowrow leaderboard``: one line, exit 2, before any episode."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from crowrow_env.study.cli import main
from crowrow_env.study.config import (
    DEFAULT_CONFIG,
    LeaderboardConfigError,
    load_config,
    parse_config,
)


def _cfg() -> dict:
    return yaml.safe_load(DEFAULT_CONFIG.read_text())


def _usage_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


@pytest.mark.parametrize("kind", ["folder", "binary", "fifo", "deep", "duplicate"])
def test_a_bad_config_file_is_one_line_before_any_episode(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str) -> None:
    import os

    path = tmp_path / "lb.yaml"
    expect = {"folder": "is a folder", "binary": "not a UTF-8 text file",
              "fifo": "is a FIFO", "deep": "nested more than 64 levels",
              "duplicate": "'seeds' is given twice"}[kind]
    if kind == "folder":
        path.mkdir()
    elif kind == "binary":
        path.write_bytes(bytes(range(256)) * 4)
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "deep":
        path.write_text("seeds: " + "[" * 100_000)
    else:
        path.write_text("seeds: 3\nseeds: 4\n")
    err = _usage_error(capsys, ["leaderboard", "--config", str(path), "--out",
                                str(tmp_path / "out"), "--no-progress"])
    assert f"leaderboard config file {path}" in err and expect in err
    assert not (tmp_path / "out" / "leaderboard.json").exists()


@pytest.mark.parametrize(("size", "expect"), [
    ([100_000, 100_000], r"must be \[W, H\], integers in \[8, 4096\], got \[100000, 100000\]"),
    ([160], r"must be \[W, H\]"), (["160", 120], r"must be \[W, H\]")])
def test_image_size_is_bounded_by_the_env(size: list, expect: str) -> None:
    cfg = _cfg()
    cfg["tracks"]["pixels"]["env"]["image_size"] = size
    with pytest.raises(LeaderboardConfigError,
                       match=r"leaderboard config key 'tracks\.pixels\.env\.image_size': "
                             + expect):
        parse_config(cfg)


def test_a_huge_image_size_is_a_usage_error(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _cfg()
    cfg["tracks"]["paper"]["env"]["image_size"] = [100_000, 100_000]
    path = tmp_path / "lb.yaml"
    path.write_text(yaml.safe_dump(cfg))
    err = _usage_error(capsys, ["leaderboard", "--config", str(path), "--out",
                                str(tmp_path / "out"), "--no-progress"])
    assert "'tracks.paper.env.image_size'" in err


@pytest.mark.parametrize(("edit", "expect"), [
    (lambda c: c["tracks"]["paper"]["env"].update(obs_type="banana"),
     r"'tracks\.paper\.env\.obs_type': bad value 'banana'"),
    (lambda c: c["tracks"]["paper"].update(policies=[]), r"'tracks\.paper\.policies': must "
                                                         r"be a non-empty list"),
    (lambda c: c["tracks"]["paper"].update(scenarios=["paper", "paper"]),
     r"'tracks\.paper\.scenarios': lists a name twice"),
    (lambda c: c.update(tracks={}), r"'tracks': must be a non-empty mapping"),
    (lambda c: c.pop("seeds"), r"'seeds': required"),
    (lambda c: c["quick"]["scenarios"].update(moon=["paper"]),
     r"'quick\.scenarios\.moon': unknown key; allowed: \['features', 'paper', 'pixels', 'field'\]"),
])
def test_more_bad_configs_name_the_key(edit, expect: str) -> None:  # noqa: ANN001
    cfg = _cfg()
    edit(cfg)
    with pytest.raises(LeaderboardConfigError, match=expect):
        parse_config(cfg)


def test_a_config_extends_the_shipped_one(tmp_path: Path) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text(f"extends: {DEFAULT_CONFIG}\nseeds: 3\nquick: {{seeds: 1}}\n")
    mine, shipped = load_config(path), load_config()
    assert (mine.seeds, mine.quick_seeds) == (3, 1)
    assert mine.tracks == shipped.tracks and mine.quick_duration == shipped.quick_duration
    assert mine.quick_scenarios == shipped.quick_scenarios


def test_the_reference_defaults_to_the_first_policy() -> None:
    cfg = parse_config({"seeds": 2, "tracks": {"t": {
        "env": {"dynamics": "kinematic"}, "scenarios": ["nominal"],
        "policies": ["baselines:UVC", "baselines:RIBVS"]}}})
    (track,) = cfg.tracks
    assert (track.name, track.reference, track.description) == ("t", "baselines:UVC", "")


def test_the_leaderboard_module_keeps_the_config_names() -> None:
    from crowrow_env.study import config, leaderboard

    for name in ("load_config", "parse_config", "LeaderboardConfig", "Track",
                 "LeaderboardConfigError", "DEFAULT_CONFIG"):
        assert getattr(leaderboard, name) is getattr(config, name)
