"""``crowrow leaderboard --add SPEC``: only the new policy's episodes, ranked against an
earlier leaderboard's episodes when the commit-independent inputs match (recomputed,
with the reason, when they do not); bad input is one line and exit 2 before any episode;
a spec resolves from the current folder; docs/leaderboard.md's "Rank your own policy"
runs as written."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from crowrow_env.study import leaderboard_run
from crowrow_env.study.cli import main

ROOT = Path(__file__).resolve().parents[2]
BOARD = {"seeds": 2, "miscalibrate": "camera", "tracks": {
    "mine": {"description": "kinematic", "scenarios": ["nominal"],
             "env": {"obs_type": "features", "feature_source": "geometry",
                     "dynamics": "kinematic"},
             "policies": ["baselines:RIBVS", "baselines:UVC"],
             "reference": "baselines:RIBVS"}},
    "quick": {"seeds": 2, "duration": 1.0, "scenarios": {"mine": ["nominal"]}}}


def _args(cfg: Path, out: Path, *more: str) -> list[str]:
    return ["leaderboard", "--config", str(cfg), "--quick", "--workers", "1",
            "--no-progress", "--out", str(out), *more]


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("board")
    cfg = tmp / "board.yaml"
    cfg.write_text(yaml.safe_dump(BOARD))
    assert main(_args(cfg, tmp / "base")) == 0
    return cfg, tmp / "base" / "leaderboard.json"


def _count_jobs(monkeypatch: pytest.MonkeyPatch) -> list:
    seen: list = []
    real = leaderboard_run.run_jobs

    def counting(jobs, **kw):  # noqa: ANN001, ANN202
        seen.extend(jobs)
        return real(jobs, **kw)

    monkeypatch.setattr(leaderboard_run, "run_jobs", counting)
    return seen


def test_add_runs_only_the_new_policy_and_ranks_it_with_the_stored_episodes(
        board: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture) -> None:
    cfg, against = board
    seen = _count_jobs(monkeypatch)
    assert main(_args(cfg, tmp_path / "mine", "--add", "baselines:IBVS",
                      "--against", str(against))) == 0
    assert {j.spec for j in seen} == {"baselines:IBVS"} and len(seen) == 2
    assert "ranked against the episodes of" in capsys.readouterr().out
    table = json.loads((tmp_path / "mine" / "leaderboard.json").read_text())
    earlier = json.loads(against.read_text())
    cell = table["tracks"]["mine"]["scenarios"]["nominal"]["policies"]
    assert set(cell) == {"RIBVS", "UVC", "IBVS"}
    old = earlier["tracks"]["mine"]["scenarios"]["nominal"]["policies"]
    for name in ("RIBVS", "UVC"):  # the stored episodes, unchanged
        assert cell[name]["episodes"] == old[name]["episodes"]
        assert cell[name]["metrics"] == old[name]["metrics"]
    assert table["added"] == {"spec": "baselines:IBVS", "against": str(against),
                              "reused": True, "reason": None}
    assert table["provenance"]["config_hash"] == earlier["provenance"]["config_hash"]
    md = (tmp_path / "mine" / "leaderboard.md").read_text()
    assert "Added policy `baselines:IBVS`: ranked against the stored episodes" in md


def test_add_recomputes_and_says_why_when_the_inputs_differ(
        board: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture) -> None:
    cfg, against = board
    seen = _count_jobs(monkeypatch)
    assert main(_args(cfg, tmp_path / "mine", "--add", "baselines:IBVS", "--against",
                      str(against), "--miscalibrate", "belief")) == 0
    assert {j.spec for j in seen} == {"baselines:IBVS", "baselines:RIBVS", "baselines:UVC"}
    out = capsys.readouterr().out
    assert "recomputing every policy's episodes: miscalibrate 'camera' there, 'belief' here" \
        in out
    table = json.loads((tmp_path / "mine" / "leaderboard.json").read_text())
    assert table["added"]["reused"] is False and "miscalibrate" in table["added"]["reason"]


def test_add_recomputes_when_a_stored_policys_checkpoint_changed(
        board: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture) -> None:
    cfg, against = board
    t = json.loads(against.read_text())
    assert t["provenance"]["inputs"]["checkpoints"] == {"baselines:RIBVS": [None],
                                                        "baselines:UVC": [None]}
    t["provenance"]["inputs"]["checkpoints"]["baselines:UVC"] = ["0" * 64]
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(t))
    seen = _count_jobs(monkeypatch)
    assert main(_args(cfg, tmp_path / "mine", "--add", "baselines:IBVS",
                      "--against", str(edited))) == 0
    assert len(seen) == 6
    assert "baselines:UVC: its checkpoints differ" in capsys.readouterr().out


def _other_schema(tmp: Path, against: Path) -> Path:
    t = json.loads(against.read_text())
    t["schema"] = "crowrow.leaderboard/1"
    p = tmp / "old.json"
    p.write_text(json.dumps(t))
    return p


def _other_config(tmp: Path, against: Path) -> Path:
    t = json.loads(against.read_text())
    t["provenance"]["inputs"]["config_hash"] = "0" * 64
    p = tmp / "other.json"
    p.write_text(json.dumps(t))
    return p


@pytest.mark.parametrize(("extra", "message"), [
    (lambda tmp, a: ["--add", "baselines:IBVS", "--track", "nope"],
     "--track 'nope': not a track of the config"),
    (lambda tmp, a: ["--add", "no_such_module_xyz:Policy"], "cannot import"),
    (lambda tmp, a: ["--add", "baselines:NoSuch"], "has no 'NoSuch'"),
    (lambda tmp, a: ["--add", "baselines:IBVS", "--against", str(_other_schema(tmp, a))],
     "schema 'crowrow.leaderboard/1', expected 'crowrow.leaderboard/2'"),
    (lambda tmp, a: ["--add", "baselines:IBVS", "--against", str(_other_config(tmp, a))],
     "made from another config"),
    (lambda tmp, a: ["--add", "baselines:IBVS", "--against", str(tmp / "none.json")],
     "not a readable leaderboard JSON"),
    (lambda tmp, a: ["--track", "mine"], "--track and --against go with --add SPEC"),
])
def test_add_bad_input_is_one_line_and_exit_2_before_any_episode(
        board: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture, extra, message: str) -> None:  # noqa: ANN001
    cfg, against = board
    seen = _count_jobs(monkeypatch)
    with pytest.raises(SystemExit) as exc:
        main(_args(cfg, tmp_path / "mine", *extra(tmp_path, against)))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert seen == [] and not (tmp_path / "mine").exists()


MODULE = '''
import numpy as np


class Straight:
    @classmethod
    def from_env(cls, env, **kwargs):
        return cls()

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(1, dtype=np.float32), None
'''


def test_a_spec_resolves_from_the_current_folder_under_crowrow(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The console script's sys.path starts with its bin folder, not the current one."""
    (tmp_path / "here_policy_xyz.py").write_text(MODULE)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    monkeypatch.delitem(sys.modules, "here_policy_xyz", raising=False)
    assert main(["evaluate", "here_policy_xyz:Straight", "--seeds", "1", "--duration", "0.3",
                 "--dynamics", "kinematic", "--feature-source", "geometry", "--workers", "1",
                 "--no-progress", "--out", str(tmp_path / "out")]) == 0
    table = json.loads((tmp_path / "out" / "table1.json").read_text())
    assert list(table["controllers"]) == ["Straight"]


def test_docs_rank_your_own_policy_runs_as_written(tmp_path: Path) -> None:
    text = (ROOT / "docs" / "leaderboard.md").read_text(encoding="utf-8")
    section = text[text.index("## Rank your own policy"):]
    section = section[:section.index("\n## ", 5)]
    blocks = re.findall(r"```bash\n(.*?)```", section, re.S)
    assert blocks and "--add my_policy:Straight" in blocks[-1]
    bindir = tmp_path / "bin"
    bindir.mkdir()
    shim = bindir / "crowrow"  # `crowrow` as the console script runs it: not via -m
    shim.write_text(f"#!{sys.executable}\nimport sys\nfrom crowrow_env.study.cli import main\n"
                    "sys.exit(main())\n")
    shim.chmod(0o755)
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "PATH": f"{bindir}{os.pathsep}{os.environ['PATH']}",
           "PYTHONPATH": str(ROOT)}
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", "\n".join(blocks)], cwd=work,
                          env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    md = (work / "mine" / "leaderboard.md").read_text()
    assert "| Straight |" in md and "ranked against the stored episodes" in md
    table = json.loads((work / "mine" / "leaderboard.json").read_text())
    assert table["episodes"] == 2  # only Straight's
    assert set(table["tracks"]["mine"]["scenarios"]["nominal"]["policies"]) == {
        "RIBVS", "UVC", "Straight"}
