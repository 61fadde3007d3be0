"""Scenario files on the one loader: ``extends:``, and the bad input that must be one
line before any episode (a FIFO, a key given twice, deep nesting)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from crowrow_env.scenario import SCENARIO_DIR, ScenarioError, load_scenario
from crowrow_env.study.cli import main

CHEAP = ["--seeds", "1", "--duration", "0.2", "--dynamics", "kinematic",
         "--feature-source", "geometry", "--workers", "1", "--no-progress"]


def test_a_user_scenario_extends_a_shipped_one_by_name_or_path(tmp_path: Path) -> None:
    paper = load_scenario("paper")
    by_name = tmp_path / "faster.yaml"
    by_name.write_text("extends: paper\nv_d: 2.0\nfield: {gap_prob: 0.3}\n")
    sc = load_scenario(by_name)
    assert (sc.name, sc.v_d, sc.field.gap_prob) == ("faster", 2.0, 0.3)
    assert sc.field.size_variation == paper.field.size_variation and sc.lag == paper.lag
    rel = os.path.relpath(SCENARIO_DIR / "nominal.yaml", tmp_path)
    by_path = tmp_path / "noisy.yaml"
    by_path.write_text(f"extends: {rel}\nnoise: {{px: 1.5}}\n")
    sc = load_scenario(by_path, {"noise": {"rad": 0.02}})
    assert (sc.noise.px, sc.noise.rad, sc.v_d) == (1.5, 0.02, load_scenario("nominal").v_d)


def test_the_shipped_scenarios_that_extend_paper_say_only_what_differs() -> None:
    for name in ("paper_follow", "fast", "wide_start"):
        text = (SCENARIO_DIR / f"{name}.yaml").read_text()
        assert "extends: paper" in text
        for key in ("miscalibration", "lag", "noise", "appearance", "duration"):
            assert f"\n{key}:" not in text, (name, key)


def test_a_bad_key_in_an_extending_file_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("extends: paper\nfield: {gap_prop: 0.3}\n")
    with pytest.raises(ScenarioError, match=r"bad\.yaml: unknown scenario key 'field\.gap_prop'"):
        load_scenario(path)


def test_a_duplicated_key_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "dup.yaml"
    path.write_text("v_d: 1.0\nduration: 5.0\nv_d: 2.0\n")
    with pytest.raises(ScenarioError, match=r"dup\.yaml: malformed YAML at line 3.*'v_d' is "
                                            r"given twice"):
        load_scenario(path)


def _usage_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_a_fifo_as_scenario_path_is_one_line_naming_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    err = _usage_error(capsys, ["evaluate", "--scenario", str(fifo),
                                "--out", str(tmp_path / "o"), *CHEAP])
    assert "pipe.yaml: is a FIFO (named pipe), not a YAML file" in err
    assert not (tmp_path / "o" / "table1.json").exists()


def test_a_deeply_nested_scenario_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "deep.yaml"
    path.write_text("v_d: " + "[" * 100_000 + "\n")
    err = _usage_error(capsys, ["evaluate", "--scenario", str(path),
                                "--out", str(tmp_path / "o"), *CHEAP])
    assert "deep.yaml: malformed YAML" in err and "nested more than 64 levels" in err
