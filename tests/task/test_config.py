"""The one config loader (crowrow_env/config.py): safe YAML reading, ``extends:``, typed
records, and every shipped config loading to the same record as before the loader."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from crowrow_env import config as loader
from crowrow_env.config import ConfigError, Kind
from crowrow_env.scenario import ScenarioError
from tests import config_snapshot

KIND = Kind("thing", ranges={"n": (1, 10, "items"), "sub.x": (0.0, 1.0, "m")})


@dataclass(frozen=True)
class Sub:
    x: float = 0.5
    mode: Literal["a", "b"] = "a"


@dataclass(frozen=True)
class Thing:
    n: int
    pair: tuple[float, float] = (0.0, 0.0)
    names: tuple[str, ...] = ()
    sub: Sub = field(default_factory=Sub)
    opt: float | None = None


def _write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------- the shipped configs
#: The seed blocks every scenario has had since the train/validation/dev/test split (the
#: one intended change of the records); dev and test together are the old test range.
SEED_BLOCKS = {"train": ("tuple", 0, 98_999), "validation": ("tuple", 99_000, 99_999),
               "dev": ("tuple", 1_000_000, 1_000_499), "test": ("tuple", 1_000_500, 1_000_999)}


def test_every_shipped_config_loads_to_the_record_it_had_before() -> None:
    """Every scenario, harness setting, agent config and the leaderboard config equals
    the snapshot taken before the configs moved onto the loader (floats by repr), apart
    from the seed blocks, an absent ``eval.env_variants`` that is now a None field, the
    whole field's scenarios and records, the agent configs added or re-tuned since, and
    the generalist in the leaderboard's tracks."""
    new = config_snapshot.canonical(config_snapshot.records())
    old = config_snapshot.snapshot()
    # the whole-field scenarios came after the snapshot (docs/field.md), with the
    # ``layout`` and ``coverage`` records, which every other scenario leaves None
    assert set(new["scenarios"]) - set(old["scenarios"]) == {"field", "field_gaps"}
    for name in ("field", "field_gaps"):
        del new["scenarios"][name]
        del new["harness"][name]
    assert set(new["scenarios"]) == set(old["scenarios"])
    for name in new["scenarios"]:
        assert new["scenarios"][name].pop("layout") is None, name
        assert new["scenarios"][name].pop("coverage") is None, name
        assert new["scenarios"][name].pop("seeds") == SEED_BLOCKS
        assert old["scenarios"][name].pop("seeds") == {
            "train": ("tuple", 0, 99_999), "test": ("tuple", 1_000_000, 1_000_999)}
    # agent configs changed on purpose after the snapshot (docs/agents.md): the generalist
    # and TQC are new, SAC is re-tuned, ppo_pixels trains on nominal and paper, and
    # ppo_features names what it trained on
    assert set(new["agents"]) - set(old["agents"]) == {"ppo_generalist", "tqc_features"}
    for name in ("ppo_generalist", "tqc_features", "sac_features", "ppo_pixels"):
        new["agents"].pop(name)
        old["agents"].pop(name, None)
    assert new["agents"]["ppo_features"]["raw"].pop("trained_on") == ["paper", "fast"]
    for name, rec in new["agents"].items():
        assert rec["eval"].pop("env_variants") is None, name
    # the leaderboard's entries (run sets), the pixels track's scenarios and the tracks
    # added since changed on purpose (docs/leaderboard.md); the rest is the snapshot's
    names = [t["name"] for t in old["leaderboard"]["tracks"][1:]]
    new["leaderboard"]["tracks"] = ("tuple", *[t for t in new["leaderboard"]["tracks"][1:]
                                               if t["name"] in names])
    for rec in (new, old):
        for track in rec["leaderboard"]["tracks"][1:]:
            track.pop("policies")
            track.pop("metrics", None)  # the metric set, "row" on the snapshot's tracks
            if track["name"] == "pixels":
                track.pop("scenarios")
        for key in [k for k in rec["leaderboard"] if k.startswith("quick_")]:
            rec["leaderboard"].pop(key)  # the quick subset gained the field track
    assert new == old


def test_fast_keeps_its_values_beside_paper() -> None:
    """fast.yaml extends paper but keeps what it always had: the middle row and the
    default size variation (paper: the left edge row, 0.5)."""
    from crowrow_env.scenario import load_scenario

    fast, paper = load_scenario("fast"), load_scenario("paper")
    assert (fast.field.followed, fast.field.size_variation) == ("middle", 0.3)
    assert (paper.field.followed, paper.field.size_variation) == ("left", 0.5)
    text = (loader.resolve_path("fast", loader.Kind("scenario", paper_dir())).read_text())
    assert "extends: paper" in text and "size_variation" in text


def paper_dir() -> Path:
    from crowrow_env.scenario import SCENARIO_DIR

    return SCENARIO_DIR


# ---------------------------------------------------------------- reading YAML safely
def test_an_alias_is_refused_so_a_billion_laughs_cannot_expand(tmp_path: Path) -> None:
    rows = ["a: &a [x, x, x, x, x, x, x, x, x]"]
    rows += [f"{c}: &{c} [{', '.join(['*' + p] * 9)}]" for p, c in zip("abcdefgh", "bcdefghi")]
    path = _write(tmp_path, "laughs.yaml", "\n".join(rows) + "\n")
    with pytest.raises(ConfigError, match=r"laughs\.yaml: malformed YAML at line 2.*aliases"):
        loader.read_yaml(path, KIND)


def test_a_key_given_twice_is_refused_naming_the_line(tmp_path: Path) -> None:
    path = _write(tmp_path, "dup.yaml", "n: 1\nsub:\n  x: 0.1\n  x: 0.2\n")
    with pytest.raises(ConfigError, match=r"dup\.yaml: malformed YAML at line 4.*'x' is "
                                          r"given twice"):
        loader.read_yaml(path, KIND)


def test_deep_nesting_is_one_line(tmp_path: Path) -> None:
    path = _write(tmp_path, "deep.yaml", "n: " + "[" * 100_000 + "\n")
    with pytest.raises(ConfigError, match=r"deep\.yaml: malformed YAML.*nested more than 64"):
        loader.read_yaml(path, KIND)
    ok = _write(tmp_path, "ok.yaml", "n: " + "[" * 60 + "]" * 60 + "\n")
    assert loader.read_yaml(ok, KIND) == {"n": _nested(59)}


def _nested(depth: int) -> list:
    out: list = []
    for _ in range(depth):
        out = [out]
    return out


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_a_fifo_is_named_and_never_opened(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)  # opening it for reading would wait for a writer: never returns
    with pytest.raises(ConfigError, match=r"pipe\.yaml: is a FIFO \(named pipe\), not a "
                                          r"YAML file"):
        loader.read_yaml(fifo, KIND)


@pytest.mark.parametrize(("content", "expect"), [
    (b"\xff\xfe\x00\x81binary", r"not a UTF-8 text file \(byte 0\)"),
    ("[1, 2]\n", r"must hold a mapping of thing keys, got list"),
    ("n: [1\n", r"malformed YAML at line 2"),
    (None, r"is a folder, not a YAML file"),
    ("x" * (loader.MAX_FILE_BYTES + 1), r"larger than"),
])
def test_bad_files_are_one_line_naming_the_file(tmp_path: Path, content, expect) -> None:
    path = tmp_path / "f.yaml"
    if content is None:
        path.mkdir()
    else:
        _write(tmp_path, "f.yaml", content)
    with pytest.raises(ConfigError, match=r"thing file .*f\.yaml.*" + expect):
        loader.read_yaml(path, KIND)
    with pytest.raises(ConfigError, match="thing file not found"):
        loader.read_yaml(tmp_path / "missing.yaml", KIND)


def test_an_empty_file_is_an_empty_mapping(tmp_path: Path) -> None:
    assert loader.read_yaml(_write(tmp_path, "e.yaml", ""), KIND) == {}
    assert loader.read_yaml(_write(tmp_path, "c.yaml", "# nothing\n"), KIND) == {}


def test_exponents_are_floats(tmp_path: Path) -> None:
    assert loader.read_yaml(_write(tmp_path, "e.yaml", "a: 1e3\nb: -5E-3\n"), KIND) == \
        {"a": 1000.0, "b": -0.005}


# ---------------------------------------------------------------- extends
def test_extends_merges_the_parent_under_the_file(tmp_path: Path) -> None:
    kind = Kind("thing", tmp_path)
    _write(tmp_path, "base.yaml", "n: 3\nsub: {x: 0.2, mode: b}\nnames: [p, q]\n")
    (tmp_path / "more").mkdir()
    _write(tmp_path, "more/mid.yaml", "extends: ../base.yaml\nsub: {x: 0.7}\n")
    child = _write(tmp_path, "child.yaml", "extends: more/mid.yaml\nnames: [r]\n")
    assert loader.load_file(child, kind) == {"n": 3, "sub": {"x": 0.7, "mode": "b"},
                                             "names": ["r"]}
    by_name = _write(tmp_path, "named.yaml", "extends: base\nn: 4\n")
    assert loader.load_file(by_name, kind)["n"] == 4
    assert loader.extend({"extends": "base", "n": 5}, kind)["sub"]["mode"] == "b"


@pytest.mark.parametrize(("text", "expect"), [
    ("extends: 5\n", r"'extends' must be the name or path of another thing file, got 5"),
    ("extends: nowhere\n", r"'extends': unknown thing 'nowhere'; available"),
    ("extends: nowhere.yaml\n", r"'extends': thing file not found"),
    ("extends: loop.yaml\n", r"'extends' makes a cycle: loop\.yaml -> loop\.yaml"),
])
def test_bad_extends_is_one_line(tmp_path: Path, text: str, expect: str) -> None:
    path = _write(tmp_path, "loop.yaml", text)
    with pytest.raises(ConfigError, match=expect):
        loader.load_file(path, Kind("thing", tmp_path))


def test_merge_copies_and_replaces_lists() -> None:
    base = {"a": {"b": [1, 2], "c": 1}}
    out = loader.merge(base, {"a": {"b": [3]}})
    assert out == {"a": {"b": [3], "c": 1}} and base == {"a": {"b": [1, 2], "c": 1}}
    out["a"]["c"] = 9
    assert base["a"]["c"] == 1


# ---------------------------------------------------------------- typed records
@pytest.mark.parametrize(("data", "expect"), [
    ({}, r"thing key 'n': required"),
    ({"n": 1, "m": 2}, r"unknown thing key 'm'; allowed keys: \['n', 'pair', 'names', 'sub', "
                       r"'opt'\]"),
    ({"n": "four"}, r"thing key 'n' must be a number in \[1, 10\] items, got 'four'"),
    ({"n": True}, r"thing key 'n' must be a number"),
    ({"n": 2.5}, r"thing key 'n' must be an integer"),
    ({"n": 11}, r"thing key 'n': 11 is out of range; allowed: in \[1, 10\] items"),
    ({"n": 1, "sub": {"x": float("nan")}}, r"thing key 'sub\.x' must be finite"),
    ({"n": 1, "sub": {"mode": "c"}}, r"thing key 'sub\.mode': bad value 'c'; allowed: "
                                     r"\['a', 'b'\]"),
    ({"n": 1, "sub": 3}, r"thing key 'sub' must be a mapping"),
    ({"n": 1, "pair": [1, 2, 3]}, r"thing key 'pair' must be a list of 2"),
    ({"n": 1, "names": ["a", 3]}, r"thing key 'names\[1\]' must be a string"),
    ([1], r"thing must be a mapping, got list"),
])
def test_bad_values_name_the_key_path(data, expect: str) -> None:
    with pytest.raises(ConfigError, match=expect):
        loader.build(Thing, data, KIND)


def test_build_converts_by_the_type_hints() -> None:
    t = loader.build(Thing, {"n": 2, "pair": 0.5, "names": ["a"], "opt": None,
                             "sub": {"x": 1}}, KIND)
    assert t == Thing(2, (0.5, 0.5), ("a",), Sub(1.0, "a"), None)
    assert isinstance(t.sub.x, float)


def test_the_error_classes_are_one() -> None:
    from agents.config import AgentConfigError
    from crowrow_env.study.config import LeaderboardConfigError
    from crowrow_env.study.errors import ConfigError as StudyConfigError

    assert ScenarioError is AgentConfigError is LeaderboardConfigError is StudyConfigError \
        is ConfigError
    assert issubclass(ConfigError, ValueError)
