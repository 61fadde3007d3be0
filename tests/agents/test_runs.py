"""Run sets: ``crowrow train CONFIG --runs N``, checkpoint selection on validation and
its metadata, scaled frequencies, progress, ``--resume``, run-set specs (``Name[k]``)
and ``ckpt:`` specs (agents.runs, agents.callbacks, agents.run_set)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import crowrow_env  # noqa: F401  (registers the ids)
from agents.config import CONFIG_DIR, AgentConfigError, load_config, parse_config
from agents.run_set import RunSet, check_fits, run_paths, ship_runs
from agents.training import scaled_freq, train, trained_on
from crowrow_env.study.cli import main as cli_main
from crowrow_env.study.run_specs import expand_runs
from crowrow_env.study.specs import resolve


def _tiny(tmp_path: Path, name: str = "tiny_gen") -> Path:
    """The generalist config shrunk to a smoke run on the kinematic plant: 2 envs
    (paper, nominal), 2 validation variants, 0.5 s validation episodes."""
    raw = yaml.safe_load((CONFIG_DIR / "ppo_generalist.yaml").read_text())
    raw.update(name=name, n_envs=2, n_timesteps=256, trained_on=["paper", "nominal"])
    raw["env_kwargs"]["dynamics"] = "kinematic"
    raw["env_variants"] = raw["env_variants"][:2]
    raw["eval"] = {"freq": 128, "n_episodes": 2, "env_variants": raw["eval"]["env_variants"][:2],
                   "env_kwargs": {"scenario_overrides": {"duration": 0.5}}}
    raw["checkpoint"] = {"freq": 128}
    raw["hyperparams"].update(n_steps=32, batch_size=32, n_epochs=1)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.fixture(scope="module")
def run_set(tmp_path_factory):
    """Two runs (seeds 5 and 6) through the CLI, 2 workers, output redirected."""
    tmp = tmp_path_factory.mktemp("runs")
    cfg = _tiny(tmp)
    root = tmp / "set"
    rc = cli_main(["train", str(cfg), "--runs", "2", "--seed", "5", "--n-timesteps", "128",
                   "--out", str(root)])
    assert rc == 0
    return cfg, root


def test_runs_write_one_folder_per_seed_and_a_summary(run_set):
    _, root = run_set
    for seed in (5, 6):
        run = root / str(seed)
        assert (run / "final.zip").is_file() and (run / "evaluations.npz").is_file()
        assert (run / "best" / "best_model.zip").is_file()
        assert any((run / "tb").rglob("events.out.tfevents.*"))
        assert json.loads((run / "final.json").read_text())["seed"] == seed
    assert (root / "summary.png").stat().st_size > 10_000
    summary = json.loads((root / "summary.json").read_text())
    assert [r["seed"] for r in summary["runs"]] == [5, 6]
    assert all(r["cpu_s"] > 0 and r["decisions_per_s"] > 0 for r in summary["runs"])
    # the IQM of two runs is their mean (rliable trims nothing from two values)
    t = summary["iqm"]["timesteps"]
    assert t and t[-1] == 128
    logs = [np.load(root / str(s) / "evaluations.npz") for s in (5, 6)]
    last = np.mean([log["results"][-1].mean() for log in logs])
    assert summary["iqm"]["return"][-1] == pytest.approx(last, abs=1e-3)


def test_metadata_names_selection_trained_on_hash_and_commit(run_set):
    cfg, root = run_set
    best = json.loads((root / "5" / "best" / "best_model.json").read_text())
    final = json.loads((root / "5" / "final.json").read_text())
    assert best["trained_on"] == ["paper", "nominal"]
    assert best["selection_rule"] == "best validation success, then return"
    assert best["selection_seeds"] == [99000, 99001]
    assert all(99_000 <= s <= 99_999 for s in best["selection_seeds"])
    assert len(best["config_hash"]) == 64 and best["config_hash"] == final["config_hash"]
    assert final["config"]["n_timesteps"] == 128 == final["n_timesteps"]  # as run
    assert final["commit"] == "unknown" or len(final["commit"].removesuffix("+dirty")) == 40
    # the selected checkpoint is the best validation by the rule, over every validation
    log = np.load(root / "5" / "evaluations.npz")
    scores = [(s.mean(), r.mean()) for s, r in zip(log["successes"], log["results"])]
    i = max(range(len(scores)), key=lambda j: (scores[j], -j))
    assert best["validation"]["timesteps"] == int(log["timesteps"][i])
    assert best["validation"]["return"] == pytest.approx(scores[i][1])


def test_final_validation_is_of_the_final_model(run_set):
    """The last validation is at the run's last step and is the final model's, written
    in final.json; no periodic validation there sees the model before its last update."""
    _, root = run_set
    log = np.load(root / "6" / "evaluations.npz")
    final = json.loads((root / "6" / "final.json").read_text())
    assert int(log["timesteps"][-1]) == final["timesteps"]
    assert list(log["timesteps"]).count(final["timesteps"]) == 1
    assert final["validation"]["return"] == pytest.approx(log["results"][-1].mean())


def test_frequencies_scale_with_the_steps():
    assert scaled_freq(50_000, 200_000, 200_000, 4) == 50_000
    assert scaled_freq(50_000, 20_000, 200_000, 4) == 5_000
    assert scaled_freq(50_000, 16, 200_000, 4) == 4  # at least one VecEnv step
    cfg = load_config("ppo_generalist")
    assert trained_on(cfg) == ["paper", "nominal", "curved", "fast"]


def test_progress_is_one_line_per_share_when_redirected(tmp_path, capsys):
    cfg = _tiny(tmp_path, "tiny_progress")
    train(cfg, seed=0, n_timesteps=128, out=tmp_path / "p", tty=False, label="x: ")
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("x: ")]
    assert len(lines) >= 10 and lines[-1].startswith("x: 128/128 steps")
    assert all("decisions/s" in ln for ln in lines)


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    cfg = _tiny(tmp_path, "tiny_resume")
    out = tmp_path / "r"
    train(cfg, seed=1, n_timesteps=128, out=out, progress_bar=False)
    (out / "final.zip").unlink()
    res = train(cfg, seed=1, n_timesteps=256, out=out, progress_bar=False, resume=True)
    assert res.timesteps == 256
    log = np.load(out / "evaluations.npz")
    # the first part's validations (every 64 steps, as scaled to 128) are kept
    assert list(log["timesteps"]) == [64, 128, 256]
    meta = json.loads((out / "final.json").read_text())
    assert meta["timesteps"] == 256 and meta["cpu_s"] > 0


@pytest.mark.parametrize("argv,match", [
    (["ppo_generalist", "--runs", "0"], "--runs must be >= 1"),
    (["ppo_generalist", "--seed", "-1"], "--seed must be in [0, 4294967295]"),
    (["ppo_generalist", "--seed", "4294967295", "--runs", "2"], "the last seed passes"),
    (["ppo_generalist", "--runs", "2", "--workers", "0"], "--workers must be >= 1"),
    (["no_such_config", "--runs", "2"], "unknown agent config"),
    (["ppo_generalist", "--address", "127.0.0.1:1"], "--address needs --backend ray"),
])
def test_bad_train_input_is_one_line_and_exit_2(argv, match, capsys, monkeypatch):
    import agents.training as training

    def boom(*a, **k):
        raise AssertionError("an env was built")

    monkeypatch.setattr(training, "make_env", boom)
    with pytest.raises(SystemExit) as exc:
        cli_main(["train", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]


def test_config_trained_on_and_reward_weights_are_checked():
    raw = yaml.safe_load((CONFIG_DIR / "ppo_generalist.yaml").read_text())
    with pytest.raises(AgentConfigError, match="trained_on"):
        parse_config({**raw, "trained_on": ["paper", "sparse"]})
    bad = {**raw, "env_kwargs": {**raw["env_kwargs"], "reward_weights": {"c_near": -1}}}
    with pytest.raises(AgentConfigError, match="reward_weights"):
        parse_config(bad)


def test_run_set_specs_and_one_run_each(run_set, tmp_path, monkeypatch):
    """A shipped run set: ``Name`` is every run, ``Name[k]`` run k alone."""
    import agents.run_set as rs

    _, root = run_set
    shipped = ship_runs(root, "tiny_gen", dest=tmp_path)
    assert [p.parent.name for p in shipped] == ["run0", "run1"]
    assert run_paths(tmp_path / "tiny_gen") == shipped
    meta = json.loads(shipped[1].with_suffix(".json").read_text())
    assert meta["shipped_from"] == "set/6/best/best_model.zip"
    assert (shipped[1].parent / meta["vecnormalize"]).is_file()
    monkeypatch.setattr(rs, "CHECKPOINT_DIR", tmp_path)

    class Tiny(RunSet):
        run_set = "tiny_gen"

    assert Tiny.n_runs == 2 and Tiny.default_checkpoint == shipped[0]
    base = f"{Tiny.__module__}:{Tiny.__qualname__}"
    assert Tiny.run_specs() == [f"{base}[0]", f"{base}[1]"]
    one = Tiny.run(1)
    assert one.default_checkpoint == shipped[1] and one.n_runs == 1
    assert one.run_specs() == [f"{base}[1]"]
    with pytest.raises(ValueError, match=r"no such run; it has runs 0..1"):
        Tiny.run(2)
    env = gym.make("crowrow_env:CropRow-v0", scenario="paper", dynamics="kinematic")
    obs, _ = env.reset(seed=0)
    action, _ = one.from_env(env.unwrapped).predict(obs, None, np.array([True]), True)
    assert action.shape == (1,) and abs(float(action[0])) <= 1.5


def test_shipped_specs_expand_to_their_runs():
    from agents import PPOFeatures

    assert PPOFeatures.n_runs == len(PPOFeatures.run_specs()) >= 1
    assert expand_runs("agents:PPOFeatures") == PPOFeatures.run_specs()
    assert expand_runs("baselines:RIBVS") == ["baselines:RIBVS"]
    assert resolve("agents:PPOFeatures[0]").default_checkpoint == PPOFeatures.checkpoints()[0]
    with pytest.raises(ValueError, match="not a run set"):
        resolve("baselines:RIBVS[0]")
    with pytest.raises(ValueError, match="run index is an integer"):
        resolve("agents:PPOFeatures[-1]")


def test_ckpt_spec_loads_and_checks_the_env(run_set):
    _, root = run_set
    path = root / "5" / "final.zip"
    pol = resolve(f"ckpt:{path}")
    assert pol.default_checkpoint == path and pol.n_runs == 1
    check_fits(path, {"scenario": "paper"})
    with pytest.raises(ValueError, match="obs_type"):
        check_fits(path, {"obs_type": "rgb"})


@pytest.mark.parametrize("spec,match", [
    ("ckpt:{tmp}/nothing.zip", "no such file"),
    ("ckpt:{tmp}/notes.txt", "is a .zip written by crowrow train"),
    ("{tmp}/nothing.zip", "no such file"),
])
def test_evaluate_a_bad_checkpoint_is_one_line_and_exit_2(spec, match, tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(SystemExit) as exc:
        cli_main(["evaluate", spec.format(tmp=tmp_path), "--seeds", "1", "--no-progress",
                  "--out", str(tmp_path / "ev")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0]
    assert not (tmp_path / "ev").exists()


def test_evaluate_runs_a_trained_checkpoint_by_its_path(run_set, tmp_path, capsys):
    _, root = run_set
    rc = cli_main(["evaluate", str(root / "5" / "final.zip"), "--seeds", "1",
                   "--duration", "0.3", "--dynamics", "kinematic", "--no-progress",
                   "--out", str(tmp_path / "ev")])
    assert rc == 0
    table = json.loads((tmp_path / "ev" / "table1.json").read_text())
    assert str(root / "5" / "final.zip") in table["controllers"]


def _shipped_metas():
    from agents import CHECKPOINT_DIR

    return sorted(CHECKPOINT_DIR.rglob("*.json"))


@pytest.mark.parametrize("path", _shipped_metas(), ids=lambda p: p.stem)
def test_shipped_metadata_says_how_it_was_selected_and_from_what(path):
    """Every shipped checkpoint names its selection rule and seeds (never a test
    seed), its config's hash, its commit, what it trained on, and steps that agree."""
    from agents.callbacks import config_hash

    meta = json.loads(path.read_text())
    for key in ("selection_rule", "selection_seeds", "config_hash", "commit", "trained_on",
                "timesteps", "n_timesteps"):
        assert key in meta, key
    assert meta["config_hash"] == config_hash(meta["config"])
    # PPO collects whole rollouts, so it may pass n_timesteps by less than one
    rollout = meta["config"].get("hyperparams", {}).get("n_steps", 1) * meta["config"]["n_envs"]
    assert 0 < meta["timesteps"] < meta["n_timesteps"] + rollout
    assert len(meta["commit"].removesuffix("+dirty")) == 40
    if meta["commit"].endswith("+dirty"):
        assert meta.get("commit_note")  # says what was uncommitted
    for s in meta["selection_seeds"] or []:
        assert 99_000 <= s <= 99_999  # validation seeds only


def test_rl_zoo3_config_is_ppo_features_problem():
    """configs/agents/rl_zoo3.yml trains each learnable id (whose keywords and wrapper
    stack are ppo_features.yaml's, tests/agents/test_learnable.py) with ppo_features.yaml's
    training faults, hyperparameters, normalisation, policy and steps."""
    import ast

    from crowrow_env.learnable import LEARN_IDS

    zoo = yaml.safe_load((CONFIG_DIR / "rl_zoo3.yml").read_text())
    ours = load_config("ppo_features")
    assert set(zoo) == set(LEARN_IDS)
    for name, entry in zoo.items():
        assert "env_wrapper" not in entry, name  # the id is the stack
        assert entry["env_kwargs"] == {"train_wrappers": ours.train_wrappers}, name
        for k, v in ours.hyperparams.items():
            assert entry[k] == v, (name, k)
        assert entry["n_timesteps"] == ours.n_timesteps and entry["n_envs"] == ours.n_envs
        assert ast.literal_eval(entry["normalize"]) == ours.normalize
        assert entry["policy"] == ours.policy
        pk = entry["policy_kwargs"]
        assert "net_arch=dict(pi=[64, 64], vf=[64, 64])" in pk and "log_std_init=-1.0" in pk
        assert "nn.Tanh" in pk and ours.policy_kwargs["activation_fn"] == "tanh"


def test_ctrl_c_keeps_the_finished_runs(tmp_path):
    """Ctrl-C during the second of two runs: exit 130, the first run and the summary
    of the finished runs kept, the second's model saved as an interrupted final.zip
    (which --resume does not count as finished)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    cfg = _tiny(tmp_path, "tiny_int")
    root = tmp_path / "set"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.Popen(
        [sys.executable, "-m", "crowrow_env", "train", str(cfg), "--runs", "2", "--workers",
         "1", "--n-timesteps", "2000", "--out", str(root)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 600
        for line in proc.stdout:  # type: ignore[union-attr]
            if line.startswith("run seed 0 finished"):
                break
            assert time.monotonic() < deadline
        while not list((root / "1").glob("checkpoints/*.zip")):
            time.sleep(0.2)  # the second run is training
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "1 finished run(s) kept" in err
    assert (root / "0" / "final.zip").is_file()
    # the second run's final.zip is the interrupted model, marked so: not a finished run
    assert json.loads((root / "1" / "final.json").read_text())["interrupted"] is True
    summary = json.loads((root / "summary.json").read_text())
    assert [r["seed"] for r in summary["runs"]] == [0]
