"""Agent configs (agents/config.py) on the one loader: ``extends:``, and every bad
config of ``crowrow train`` a one-line usage error (exit 2) before any env is built."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from agents.config import CONFIG_DIR, MAX_ENVS, AgentConfigError, load_config, parse_config
from crowrow_env.study.cli import main


@pytest.fixture
def no_env(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if any env is built (every training env goes through gym.make)."""
    import gymnasium

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("an env was built")

    monkeypatch.setattr(gymnasium, "make", refuse)


def _good() -> dict:
    return parse_config(yaml.safe_load((CONFIG_DIR / "ppo_features.yaml").read_text())).raw


def _config(tmp_path: Path, change: dict | None = None, text: str | bytes | None = None,
            name: str = "run.yaml") -> Path:
    path = tmp_path / name
    if text is None:
        text = yaml.safe_dump({**_good(), **(change or {})})
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def _train_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(["train", *argv, "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    line = err.splitlines()[-1]
    assert "Traceback" not in err and line.startswith("crowrow train: error: "), err
    if not line.startswith("crowrow train: error: argument"):  # argparse adds its usage
        assert len(err.splitlines()) == 1, err
    return line


@pytest.mark.parametrize(("change", "expect"), [
    ({"nonsense": 1}, r"unknown agent config key 'nonsense'"),
    ({"n_envs": "four"}, r"key 'n_envs' must be a number in \[1, 64\] envs, got 'four'"),
    ({"n_envs": 10_000}, r"key 'n_envs': 10000 is out of range; allowed: in \[1, 64\] envs"),
    ({"n_timesteps": 0}, r"key 'n_timesteps': 0 is out of range"),
    ({"n_timesteps": -5}, r"key 'n_timesteps': -5 is out of range"),
    ({"env_id": "Pendulum-v1"}, r"key 'env_id': 'Pendulum-v1' is not one of"),
    ({"hyperparams": {"learning_rate": "fast"}},
     r"key 'hyperparams\.learning_rate': bad value 'fast'; allowed: a number or a linear "
     r"schedule"),
    ({"hyperparams": {"n_steps": 512.5}}, r"key 'hyperparams\.n_steps' must be an integer"),
    ({"env_kwargs": {"obs_type": "banana"}},
     r"key 'env_kwargs\.obs_type': bad value 'banana'; allowed: \['features'"),
    ({"env_kwargs": {"colour": "red"}}, r"key 'env_kwargs\.colour': not a keyword of the env"),
    ({"env_variants": [{"scenario": "moon"}]}, r"key 'env_variants\[0\]\.scenario': unknown "
                                               r"scenario 'moon'"),
    ({"env_kwargs": {"image_size": [100_000, 100_000]}}, r"env_kwargs\.image_size"),
    ({"normalize": {"norm_reword": True}}, r"key 'normalize\.norm_reword': not a keyword of "
                                           r"VecNormalize"),
    ({"eval": {"n_episodes": 0}}, r"key 'eval\.n_episodes': 0 is out of range"),
])
def test_a_bad_config_is_one_line_naming_the_key_before_any_env(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], no_env: None, change: dict,
        expect: str) -> None:
    path = _config(tmp_path, change)
    line = _train_error(capsys, [str(path)])
    assert f"agent config file {path}" in line
    with pytest.raises(AgentConfigError, match=expect):
        load_config(path)


@pytest.mark.parametrize(("text", "expect"), [
    ("algo: [ppo\n", r"malformed YAML at line 2"),
    ("", r"key 'algo': required"),
    (b"\x89PNG\r\n\x1a\n\x00\x00\xff", r"not a UTF-8 text file"),
    ("- ppo\n", r"must hold a mapping of agent config keys"),
])
def test_a_malformed_empty_or_binary_file_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], no_env: None, text, expect) -> None:
    path = _config(tmp_path, text=text)
    line = _train_error(capsys, [str(path)])
    assert str(path) in line
    with pytest.raises(AgentConfigError, match=expect):
        load_config(path)


def test_a_billion_laughs_in_env_kwargs_is_refused_at_once(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], no_env: None) -> None:
    laughs = ["lol0: &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    laughs += [f"lol{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, 9)]
    text = ("algo: ppo\npolicy: MlpPolicy\nn_timesteps: 10\nenv_kwargs:\n"
            + "".join(f"  {row}\n" for row in laughs))
    path = _config(tmp_path, text=text)
    line = _train_error(capsys, [str(path)])
    assert "aliases (*name) are not allowed" in line


@pytest.mark.parametrize("argv", [["--seed", "-1"], ["--seed", "x"], ["--n-timesteps", "0"]])
def test_bad_train_options_are_usage_errors(capsys: pytest.CaptureFixture[str], no_env: None,
                                            argv: list[str]) -> None:
    line = _train_error(capsys, ["ppo_features", *argv])
    assert argv[0] in line


def test_ppo_and_sac_features_share_one_base() -> None:
    ppo, sac = load_config("ppo_features"), load_config("sac_features")
    for key in ("env_kwargs", "env_variants", "wrappers", "seeds", "n_envs", "policy"):
        assert getattr(ppo, key) == getattr(sac, key), key
    for name in ("ppo_features", "sac_features"):
        text = (CONFIG_DIR / f"{name}.yaml").read_text()
        assert "extends: base/features.yaml" in text and "env_kwargs" not in text
    assert ppo.raw["env_variants"] == [{"scenario": "paper"}, {"scenario": "fast"}]
    assert "extends" not in ppo.raw
    assert MAX_ENVS == 64


def test_a_config_extends_a_shipped_one(tmp_path: Path) -> None:
    path = tmp_path / "longer.yaml"
    path.write_text(f"extends: {CONFIG_DIR / 'ppo_features.yaml'}\nname: longer\n"
                    "n_timesteps: 5000\nhyperparams: {learning_rate: lin_0.001}\n")
    cfg, base = load_config(path), load_config("ppo_features")
    assert (cfg.name, cfg.n_timesteps, cfg.hyperparams["learning_rate"]) == \
        ("longer", 5000, "lin_0.001")
    assert cfg.hyperparams["n_steps"] == base.hyperparams["n_steps"]
    assert cfg.env_kwargs_for(1) == base.env_kwargs_for(1)


def test_trained_on_tqc_and_reward_weights_are_checked() -> None:
    raw = _good()
    assert parse_config({**raw, "trained_on": ["fast", "paper"]}).trained_on == ("fast", "paper")
    with pytest.raises(AgentConfigError, match=r"'trained_on': \['paper'\] is not the "
                                               r"training envs' scenarios \['fast', 'paper'\]"):
        parse_config({**raw, "trained_on": ["paper"]})
    tqc = parse_config({**raw, "algo": "tqc", "hyperparams": {"top_quantiles_to_drop_per_net": 2}})
    assert tqc.algo == "tqc"
    with pytest.raises(AgentConfigError, match=r"'hyperparams\.n_epochs': not a keyword of TQC"):
        parse_config({**raw, "algo": "tqc", "hyperparams": {"n_epochs": 2}})
    env = {**raw["env_kwargs"], "reward_weights": {"bogus": 1.0}}
    with pytest.raises(AgentConfigError, match=r"'env_kwargs\.reward_weights'"):
        parse_config({**raw, "env_kwargs": env})
