"""The ``crowrow`` command line: positional specs, the up-front policy check, what it says
it wrote, the help texts, a terminal free of PyBullet's build banner, and ``--backend
ray`` without Ray."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from crowrow_env.study.cli import SUBCOMMANDS, build_parser, main
from crowrow_env.study.ray_backend import INSTALL_HINT, RayBackend, RayNotInstalledError

REPO = Path(__file__).resolve().parents[2]
FAST = ["--seeds", "1", "--duration", "1", "--dynamics", "kinematic",
        "--feature-source", "geometry", "--workers", "1", "--no-progress"]


def exploding_factory(env, **kwargs):  # noqa: ANN001, ANN201 - a factory that fails
    raise RuntimeError("boom")


def _wrote_line(out: str) -> str:
    (line,) = [ln for ln in out.splitlines() if ln.startswith("wrote")]
    return line


def test_evaluate_takes_positional_specs_and_lists_what_it_wrote(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ev"
    rc = main(["evaluate", "baselines:UVC", "--policies", "baselines:IBVS", *FAST,
               "--out", str(out)])
    assert rc == 0
    table = json.loads((out / "table1.json").read_text())
    assert set(table["controllers"]) == {"UVC", "IBVS"}
    line = _wrote_line(capsys.readouterr().out)
    names = {"table1.md", "table1.json", "fig6.png", "fig7.png", "fig8.png"}
    # and the episodes' journal (--resume, crowrow_env.study.journal)
    assert {p.name for p in out.iterdir()} == names | {"evaluate.journal.jsonl"}
    assert all(n in line for n in names)


def test_only_the_files_written_are_listed(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "failed"
    rc = main(["evaluate", "tests.study.test_cli:exploding_factory", *FAST, "--out", str(out)])
    assert rc == 1  # every episode failed: the tables say so, no figure is drawn
    assert {p.name for p in out.iterdir()} == {"table1.md", "table1.json",
                                                "evaluate.journal.jsonl"}
    line = _wrote_line(capsys.readouterr().out)
    assert "table1.md" in line and "fig6" not in line


@pytest.mark.parametrize(("spec", "message"), [
    ("numpy:pi", "'numpy:pi' names a float, not a policy"),
    ("baselines:Nope", "'baselines' has no 'Nope'"),
])
def test_a_spec_that_is_no_policy_fails_before_any_episode(
        spec: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "baselines:UVC", spec, *FAST, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err and err.startswith("crowrow evaluate")
    assert not out.exists()


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


@pytest.mark.parametrize("command", ["reproduce", "evaluate", "sweep"])
def test_every_study_command_offers_the_tracked_feature_source(command: str) -> None:
    args = build_parser().parse_args([command, "--feature-source", "tracked"])
    assert args.feature_source == "tracked"


def test_evaluate_runs_with_tracked_perception(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                               ) -> None:
    from crowrow_env.vision.tracking import RowTracker

    frames: list[bool] = []
    track = RowTracker.track

    def counted(self: RowTracker, rgb: object) -> object:
        out = track(self, rgb)
        frames.append(out.valid)
        return out

    monkeypatch.setattr(RowTracker, "track", counted)  # workers=1: runs in this process
    out = tmp_path / "tracked"
    rc = main(["evaluate", "baselines:RIBVS", "--seeds", "1", "--duration", "1",
               "--dynamics", "kinematic", "--feature-source", "tracked",
               "--image-size", "160", "120", "--workers", "1", "--no-progress",
               "--out", str(out)])
    assert rc == 0
    table = json.loads((out / "table1.json").read_text())
    assert table["feature_source"] == "tracked"
    assert len(frames) >= 10 and all(frames)  # the tracker saw every frame, row in view


def test_every_option_has_help_and_shows_its_default() -> None:
    subs = _subparsers(build_parser())
    assert set(subs) == {c.name for c in SUBCOMMANDS}
    for name, p in subs.items():
        text = " ".join(p.format_help().split())
        if name in ("reproduce", "evaluate", "sweep"):  # the study commands take a scenario
            assert "--scenario" in text and "(default: paper)" in text, name
        for action in p._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, (name, action.dest)
            if action.option_strings and action.default not in (None, False):
                assert f"(default: {action.default}" in text or "default:" in action.help, (
                    name, action.dest)
    assert "results/evaluate/" in subs["evaluate"].description
    assert "results/paper/" in subs["reproduce"].description
    assert "sweep.png" in subs["sweep"].description
    assert "results/leaderboard/" in subs["leaderboard"].description


def _clean_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO)
    return env


def test_importing_the_world_prints_no_pybullet_banner() -> None:
    proc = subprocess.run([sys.executable, "-c", "import crowrow_env.sim.world, "
                           "crowrow_env.vision.render; print('done')"],
                          cwd=REPO, env=_clean_env(), capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "done\n"
    assert "pybullet build time" not in proc.stderr


@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_the_terminal_shows_no_pybullet_banner_from_the_workers(tmp_path: Path) -> None:
    """In a terminal, C's stdout is line-buffered, so each worker's banner would show."""
    import pty

    master, slave = pty.openpty()
    cmd = [sys.executable, "-m", "crowrow_env", "evaluate", "baselines:UVC", "--seeds", "2",
           "--duration", "0.5", "--feature-source", "geometry", "--dynamics", "pybullet",
           "--workers", "2", "--no-progress", "--out", str(tmp_path / "ev")]
    proc = subprocess.Popen(cmd, cwd=REPO, env=_clean_env(), stdout=slave, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait(timeout=120) == 0
    text = b"".join(chunks).decode(errors="replace")
    assert "wrote" in text, text
    assert "pybullet build time" not in text, text


# ----------------------------------------------------------------- --backend ray
def test_backend_ray_without_ray_says_how_to_install_it(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(RayNotInstalledError):
        RayBackend()
    for cmd in ("leaderboard", "reproduce", "evaluate", "sweep"):
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--backend", "ray", "--out", str(tmp_path / cmd)])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.endswith(INSTALL_HINT), err
        assert not (tmp_path / cmd).exists()


def test_address_needs_the_ray_backend(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["leaderboard", "--quick", "--address", "127.0.0.1:6379",
              "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "--address needs --backend ray" in capsys.readouterr().err
