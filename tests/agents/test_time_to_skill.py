"""benchmarks/time_to_skill.py: the paper track's validation fields, the "beats rIBVS"
rule in both senses, the reference cache, and one line and exit 2 on bad input."""

from __future__ import annotations

import json
import math

import pytest

from benchmarks import time_to_skill as tts

REF = {"rmse_x_v": 8.0, "mad_omega": 0.05, "steady_rmse_x_v": 8.0, "successes": 4}


def test_the_checks_run_on_the_paper_tracks_validation_fields() -> None:
    kw, seeds, ref = tts.paper_track(3)
    assert seeds == [99_000, 99_001, 99_002] and kw["split"] == "validation"
    assert kw["feature_source"] == "perception" and tuple(kw["image_size"]) == (640, 480)
    assert kw["scenario"] == "paper" and kw["scenario_overrides"] == {"miscalibrate": "camera"}
    assert ref == "baselines:RIBVS"


@pytest.mark.parametrize(("change", "expect"), [
    ({}, (True, True)),
    ({"steady_rmse_x_v": 12.5}, (True, False)),  # over 1.5x the reference's
    ({"steady_rmse_x_v": 12.0}, (True, True)),  # 1.5x: within
    ({"rmse_x_v": 8.0}, (False, True)),  # not below
    ({"mad_omega": 0.06}, (False, True)),
    ({"successes": 3}, (False, True)),  # fewer successes
    ({"rmse_x_v": math.nan, "steady_rmse_x_v": math.nan}, (False, False)),
])
def test_beats_needs_the_whole_run_and_the_steady_half(change: dict, expect: tuple) -> None:
    agent = {"rmse_x_v": 7.0, "mad_omega": 0.04, "steady_rmse_x_v": 9.0, "successes": 4,
             **change}
    assert tts.beats(agent, REF) == expect


def test_the_reference_is_cached_for_the_same_fields_only(tmp_path, monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(tts, "evaluate_on", lambda *a: calls.append(a) or dict(REF))
    kw, seeds, spec = tts.paper_track(2)
    assert tts.reference(tmp_path, kw, seeds, spec, 1) == REF
    assert tts.reference(tmp_path, kw, seeds, spec, 1) == {**REF, "cached": True}
    assert len(calls) == 1
    tts.reference(tmp_path, kw, seeds[:1], spec, 1)  # other fields: computed again
    assert len(calls) == 2
    assert json.loads((tmp_path / "reference.json").read_text())["seeds"] == seeds[:1]


@pytest.mark.parametrize(("argv", "message"), [
    (["--fields", "0"], "--fields must be >= 1"),
    (["--config", "nope"], "unknown agent config 'nope'"),
    (["--vec-env", "ray"], "invalid choice"),
    (["--bogus"], "unrecognized arguments"),
])
def test_bad_input_is_one_line_and_exit_2(argv: list, message: str, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        tts.parse(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_the_run_stops_at_the_first_checkpoint_that_beats(tmp_path) -> None:
    """A tiny kinematic run whose second check beats: it stops there, each check saw a
    checkpoint with its metadata, and the time is split into its parts."""
    import time as _time

    from agents.callbacks import MetaWriter
    from agents.config import load_config
    from agents.training import selection_seeds, train, trained_on
    from tests.agents.test_runs import _tiny

    cfg = load_config(_tiny(tmp_path))
    seen: list[str] = []

    def check(spec: str) -> dict:
        path = spec.removeprefix("ckpt:")
        assert json.loads(open(path.replace(".zip", ".json")).read())["config_hash"]
        seen.append(path)
        good = len(seen) == 2
        return {"rmse_x_v": 1.0, "mad_omega": 0.1, "steady_rmse_x_v": 1.0, "successes": 1,
                "whole": good, "steady": good}

    writer = MetaWriter(cfg, {**cfg.raw, "n_timesteps": 512}, 0, "unknown",
                        selection_seeds(cfg), trained_on(cfg))
    (tmp_path / "checks").mkdir()
    cb = tts.SkillCheck(check, writer, tmp_path / "checks", 32, 128,
                        (_time.perf_counter(), tts.tree_cpu()))
    res = train(cfg, seed=0, n_timesteps=512, out=tmp_path / "run", progress_bar=False,
                callbacks=[cb])
    assert [c["timesteps"] for c in cb.checks] == [64, 128]
    assert cb.skill == cb.checks[1] and res.timesteps < 512
    assert cb.spent["rollouts"][0] > 0 and cb.spent["ppo_updates"][0] > 0
    assert cb.spent["checks"][0] > 0 and tts.tree_cpu() > 0


def test_vec_env_subproc_gives_the_same_config_with_subproc_and_its_own_hash() -> None:
    from agents.callbacks import config_hash
    from agents.config import load_config

    cfg = load_config("ppo_features")
    assert tts.with_vec_env(cfg, None) is cfg and tts.with_vec_env(cfg, cfg.vec_env) is cfg
    sub = tts.with_vec_env(cfg, "subproc")
    assert sub.vec_env == "subproc" and sub.raw["vec_env"] == "subproc"
    assert {k: v for k, v in sub.raw.items() if k != "vec_env"} == \
        {k: v for k, v in cfg.raw.items() if k != "vec_env"}
    assert sub.n_timesteps == cfg.n_timesteps and sub.name == cfg.name
    assert config_hash(sub.raw) != config_hash(cfg.raw)


def test_tree_cpu_counts_a_grandchild_its_live_parent_reaped(tmp_path) -> None:  # noqa: ANN001
    """As a SubprocVecEnv's workers under the forkserver: the child starts a grandchild
    that burns CPU and is reaped by the child, which then waits to be read."""
    import subprocess
    import sys
    import time

    flag = tmp_path / "reaped"
    code = ("import subprocess, sys, time, pathlib\n"
            "subprocess.run([sys.executable, '-c', "
            "'import time\\nt = time.process_time()\\n"
            "while time.process_time() - t < 0.6: pass'])\n"
            f"pathlib.Path({str(flag)!r}).write_text('1')\n"
            "time.sleep(30)\n")
    before = tts.tree_cpu()
    child = subprocess.Popen([sys.executable, "-c", code])
    try:
        t0 = time.monotonic()
        while not flag.exists() and time.monotonic() - t0 < 20:
            time.sleep(0.05)
        assert flag.exists()
        assert tts.tree_cpu() - before >= 0.6  # the grandchild's 0.6 s, through the child
    finally:
        child.kill()
        child.wait()
