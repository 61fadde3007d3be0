"""The SB3 agents: configs, ``crowrow train``, the learned-policy predictor, the shipped
checkpoints (agents.config, agents.training, agents.policy)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import crowrow_env  # noqa: F401  (registers the ids)
from agents import PPOFeatures, PPOPixels, SACFeatures
from agents.config import CONFIG_DIR, AgentConfigError, load_config, parse_config
from agents.policy import LearnedPolicy, load_checkpoint
from crowrow_env.study.cli import main as cli_main
from crowrow_env.study.evaluation import evaluate
from crowrow_env.wrappers import apply_wrappers

SHORT = {"scenario": "paper", "feature_source": "geometry", "dynamics": "pybullet",
         "scenario_overrides": {"duration": 3.0, "miscalibrate": "camera"}}


def _tiny_config(algo: str, tmp_path: Path) -> Path:
    """The shipped config ``algo`` (``ppo``, ``sac``: on features; ``ppo_pixels``: the CNN
    on rgb), shrunk to a smoke run on the kinematic plant."""
    name = algo if algo == "ppo_pixels" else f"{algo}_features"
    raw = load_config(CONFIG_DIR / f"{name}.yaml").raw  # its extends: resolved
    raw["name"] = f"tiny_{algo}"
    raw["n_envs"] = 2
    raw["vec_env"] = "dummy"
    raw["env_kwargs"]["dynamics"] = "kinematic"
    if algo == "ppo_pixels":
        raw["env_kwargs"]["image_size"] = [96, 72]
    raw["eval"] = {"freq": 64, "n_episodes": 1,
                   "env_kwargs": {"scenario_overrides": {"duration": 0.5}}}
    raw["checkpoint"] = {"freq": 64}
    if algo.startswith("ppo"):
        raw["hyperparams"].update(n_steps=32, batch_size=32, n_epochs=1)
    else:
        raw["hyperparams"].update(learning_starts=32, buffer_size=1000, batch_size=32)
    path = tmp_path / f"tiny_{algo}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """``crowrow train`` smoke runs of 128 steps, one per algorithm (the CLI entry point)."""
    tmp = tmp_path_factory.mktemp("train")
    out = {}
    for algo in ("ppo", "sac", "tqc", "ppo_pixels"):
        cfg = _tiny_config(algo, tmp)
        run = tmp / f"run_{algo}"
        rc = cli_main(["train", str(cfg), "--seed", "3", "--n-timesteps", "128",
                       "--out", str(run), "--no-progress"])
        assert rc == 0
        out[algo] = run
    return out


@pytest.mark.parametrize("algo", ["ppo", "sac", "tqc", "ppo_pixels"])
def test_train_smoke_writes_models_logs_and_metadata(tiny_runs, algo):
    run = tiny_runs[algo]
    assert (run / "final.zip").is_file()
    meta = json.loads((run / "final.json").read_text())
    assert meta["seed"] == 3 and meta["algo"] == algo.split("_")[0]
    assert meta["timesteps"] >= 128
    assert meta["config"]["name"] == f"tiny_{algo}"
    commit = meta["commit"]
    assert commit == "unknown" or len(commit.removesuffix("+dirty")) == 40
    ckpts = sorted((run / "checkpoints").glob("*.zip"))
    assert ckpts and all(c.with_suffix(".json").is_file() for c in ckpts)
    assert (run / "best" / "best_model.zip").is_file()
    assert (run / "best" / "best_model.json").is_file()
    assert (run / "evaluations.npz").is_file()  # the EvalCallback's log
    assert any((run / "tb").rglob("events.out.tfevents.*"))
    if algo.startswith("ppo"):  # normalises rewards: the statistics travel with each one
        assert (run / meta["vecnormalize"]).is_file()


def test_predictor_replays_the_training_wrappers_on_the_raw_env(tiny_runs):
    """The predictor on the RAW env gives exactly the model's actions on the wrapped env
    (scaled to rad/s), held for the action repeat."""
    path = tiny_runs["ppo"] / "final.zip"
    model, meta, _ = load_checkpoint(path)
    kw = {"scenario": "paper", "dynamics": "kinematic"}
    wrapped = apply_wrappers(gym.make("crowrow_env:CropRow-v0", **kw),
                             meta["config"]["wrappers"])
    raw = gym.make("crowrow_env:CropRow-v0", **kw)
    obs, _ = wrapped.reset(seed=11)
    raw_obs, _ = raw.reset(seed=11)
    pol = LearnedPolicy.from_env(raw.unwrapped, checkpoint=path)
    start = True
    for _ in range(40):
        a, _ = model.predict(obs, deterministic=True)
        for _k in range(3):
            ra, _ = pol.predict(raw_obs, None, np.array([start]), True)
            start = False
            np.testing.assert_allclose(ra, 1.5 * np.asarray(a), rtol=1e-6, atol=1e-6)
            raw_obs, *_ = raw.step(ra)
        obs, _, te, tr, _ = wrapped.step(a)
        np.testing.assert_array_equal(raw_obs, wrapped.unwrapped._meas_obs)
        if te or tr:
            break


def test_config_validation_names_the_key(tmp_path):
    good = yaml.safe_load((CONFIG_DIR / "ppo_features.yaml").read_text())
    assert parse_config(good).algo == "ppo"
    cases = [
        ({"algo": "dqn"}, "algo"),
        ({"policy": "LstmPolicy"}, "policy"),
        ({"n_timesteps": "many"}, "n_timesteps"),
        ({"nonsense": 1}, "unknown agent config key"),
        ({"hyperparams": {"n_stepz": 64}}, "hyperparams.n_stepz"),
        ({"policy_kwargs": {"activation_fn": "torch.nn.Tanh"}}, "activation_fn"),
        ({"seeds": {"train": [0, 100], "validation": [50, 60]}}, "overlap"),
        ({"env_kwargs": {"split": "test"}}, "split"),
        ({"env_id": "Pendulum-v1"}, "env_id"),
        ({"wrappers": [{"A": {}, "B": {}}]}, "wrappers"),
        ({"eval": {"frequency": 10}}, "eval"),
    ]
    for change, msg in cases:
        with pytest.raises(AgentConfigError, match=msg):
            parse_config({**good, **change})
    with pytest.raises(AgentConfigError, match="not found"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("algo: [ppo\n")
    with pytest.raises(AgentConfigError, match="YAML"):
        load_config(bad)


def test_shipped_configs_load():
    for name in ("ppo_features", "sac_features", "tqc_features", "ppo_generalist"):
        cfg = load_config(name)
        assert cfg.env_kwargs_for(0)["split"] == "train"
        assert cfg.env_kwargs_for(0)["scenario_overrides"]["miscalibrate"] == "camera"


# ---------------------------------------------------------------- checkpoints
def test_missing_and_corrupt_checkpoints_raise_naming_the_path(tiny_runs, tmp_path):
    with pytest.raises(ValueError, match="no_such.zip: no such file"):
        load_checkpoint(tmp_path / "no_such.zip")
    src = tiny_runs["ppo"] / "final.zip"
    lonely = tmp_path / "lonely.zip"
    shutil.copy(src, lonely)
    with pytest.raises(ValueError, match="lonely.zip: its metadata lonely.json is missing"):
        load_checkpoint(lonely)
    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(b"this is not a zip file")
    shutil.copy(src.with_suffix(".json"), corrupt.with_suffix(".json"))
    with pytest.raises(ValueError, match="corrupt.zip: not a readable SB3 PPO checkpoint"):
        load_checkpoint(corrupt)
    bad_meta = tmp_path / "badmeta.zip"
    shutil.copy(src, bad_meta)
    bad_meta.with_suffix(".json").write_text("{not json")
    with pytest.raises(ValueError, match="badmeta.zip: unreadable metadata"):
        load_checkpoint(bad_meta)


def test_mismatched_spaces_raise_naming_the_path(tiny_runs):
    path = tiny_runs["ppo"] / "final.zip"
    env = gym.make("crowrow_env:CropRow-v0", scenario="paper", dynamics="kinematic",
                   action_type="unicycle")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"final.zip: its observation space .* does not match"):
        LearnedPolicy.from_env(env.unwrapped, checkpoint=path)
    rgb = gym.make("crowrow_env:CropRow-v0", scenario="paper", dynamics="kinematic",
                   obs_type="rgb", image_size=(32, 24))
    with pytest.raises(ValueError, match="final.zip"):
        LearnedPolicy.from_env(rgb.unwrapped, checkpoint=path)


def test_cnn_predictor_runs_on_the_raw_rgb_env(tiny_runs):
    """The CNN agent's predictor resizes the raw rgb image itself (its wrappers) and
    matches the model's channels-first space; a features env is refused."""
    path = tiny_runs["ppo_pixels"] / "final.zip"
    model, meta, _ = load_checkpoint(path)
    assert model.observation_space.shape == (3, 60, 80)  # SB3 stores channels first
    kw = {"scenario": "nominal", "dynamics": "kinematic", "obs_type": "rgb",
          "image_size": (96, 72)}
    raw = gym.make("crowrow_env:CropRow-v0", **kw)
    obs, _ = raw.reset(seed=5)
    pol = LearnedPolicy.from_env(raw.unwrapped, checkpoint=path)
    wrapped = apply_wrappers(gym.make("crowrow_env:CropRow-v0", **kw),
                             meta["config"]["wrappers"])
    wobs, _ = wrapped.reset(seed=5)
    assert wobs.shape == (60, 80, 3)
    a, _ = model.predict(wobs, deterministic=True)
    ra, _ = pol.predict(obs, None, np.array([True]), True)
    np.testing.assert_allclose(ra, 1.5 * np.asarray(a), rtol=1e-6, atol=1e-6)
    feats = gym.make("crowrow_env:CropRow-v0", scenario="nominal", dynamics="kinematic")
    feats.reset(seed=0)
    with pytest.raises(ValueError, match="final.zip"):
        LearnedPolicy.from_env(feats.unwrapped, checkpoint=path)


PIXELS_SHORT = {"scenario": "nominal", "obs_type": "rgb", "image_size": [160, 120],
                "dynamics": "pybullet", "scenario_overrides": {"duration": 3.0,
                                                               "miscalibrate": "camera"}}


@pytest.mark.parametrize("spec,name,kwargs,max_bytes", [
    ("agents:PPOFeatures", "ppo_features", SHORT, 1_000_000),
    ("agents:SACFeatures", "sac_features", SHORT, 4_000_000),
    ("agents:PPOPixels", "ppo_pixels", PIXELS_SHORT, 5_000_000)])
def test_shipped_checkpoint_evaluates_through_the_harness(spec, name, kwargs, max_bytes):
    """A shipped agent loads with its metadata and runs a short episode through the
    harness on the raw env; the same seeds give identical metrics."""
    import agents

    zip_path = getattr(agents, spec.split(":")[1]).default_checkpoint  # run 0 of a run set
    assert zip_path.name == f"{name}.zip" and zip_path.is_file()
    assert zip_path.stat().st_size < max_bytes
    meta = json.loads(zip_path.with_suffix(".json").read_text())
    assert meta["config"]["name"] == name and "commit" in meta and "seed" in meta
    a = evaluate(spec, "crowrow_env:CropRow-v0", seeds=[1000000], env_kwargs=kwargs)
    b = evaluate(spec, "crowrow_env:CropRow-v0", seeds=[1000000], env_kwargs=kwargs)
    assert a[0].steps == b[0].steps == 300
    assert a[0].metrics.keys() == b[0].metrics.keys()
    for k, v in a[0].metrics.items():
        assert v == b[0].metrics[k] or (np.isnan(v) and np.isnan(b[0].metrics[k])), k
    assert np.all(np.abs(a[0].trace["omega"]) <= 1.5 + 1e-6)


def test_shipped_agents_are_policy_specs():
    assert issubclass(PPOFeatures, LearnedPolicy) and issubclass(SACFeatures, LearnedPolicy)
    assert issubclass(PPOPixels, LearnedPolicy)
    assert PPOFeatures.default_checkpoint.name == "ppo_features.zip"
    assert PPOPixels.default_checkpoint.name == "ppo_pixels.zip"
    with pytest.raises(ValueError, match="no checkpoint"):
        LearnedPolicy.from_env(gym.make("crowrow_env:CropRow-v0").unwrapped)


def test_ship_copies_a_run_checkpoint_that_loads(tiny_runs, tmp_path):
    from agents.training import ship

    out = ship(tiny_runs["ppo"] / "best" / "best_model.zip", "tiny", tmp_path)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["vecnormalize"] == "tiny.vecnormalize.pkl"
    assert (tmp_path / meta["vecnormalize"]).is_file()
    env = gym.make("crowrow_env:CropRow-v0", scenario="paper", dynamics="kinematic")
    obs, _ = env.reset(seed=0)
    pol = LearnedPolicy.from_env(env.unwrapped, checkpoint=out)
    action, _ = pol.predict(obs, None, np.array([True]), True)
    assert action.shape == (1,) and abs(float(action[0])) <= 1.5
    with pytest.raises(ValueError, match="needs its .zip and .json"):
        ship(tmp_path / "nothing.zip", "x", tmp_path)
