"""Bad input to the env and its policies: non-real actions, saturated unicycle actions,
reset seeds and options, non-finite omegas, episode_start lengths, image sizes and malformed
specs, each a clear error."""

from __future__ import annotations

import re

import numpy as np
import pytest

import baselines
from crowrow_env.env import MAX_IMAGE_SIDE, CropRowEnv
from crowrow_env.study import runner
from crowrow_env.study.cli import main


@pytest.fixture(scope="module")
def uni_env() -> CropRowEnv:
    env = CropRowEnv("nominal", action_type="unicycle", dynamics="kinematic")
    env.reset(seed=0)
    yield env
    env.close()


@pytest.mark.parametrize("action", [
    np.array([1.0 + 1j, 0.0]), np.array(["1.0", "0.1"]), np.array([1.0, None], dtype=object),
    "0.1", ["1.0", "0.1"], b"01"])
def test_a_non_real_action_is_a_value_error(uni_env: CropRowEnv, action: object) -> None:
    with pytest.raises(ValueError, match="action must be real numbers"):
        uni_env.step(action)


def test_the_string_0_1_is_not_an_omega_action() -> None:
    env = CropRowEnv("nominal", dynamics="kinematic")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="real numbers"):
        env.step("0.1")
    env.close()


def test_wheel_saturation_of_a_unicycle_action_is_reported(uni_env: CropRowEnv) -> None:
    """[3.0, 1.5] lies in the Box but needs a wheel faster than 15 rad/s: the applied
    action differs from the command, and info says so."""
    assert uni_env.action_space.contains(np.array([3.0, 1.5], np.float32))
    *_, info = uni_env.step(np.array([3.0, 1.5], np.float32))
    assert info["action_clipped"] is True
    assert max(abs(w) for w in info["wheel_commands"]) > 15.0
    *_, info = uni_env.step(np.array([1.0, 0.1], np.float32))
    assert info["action_clipped"] is False


@pytest.mark.parametrize("seed", [1.5, True, np.float64(2.0), "3"])
def test_a_reset_seed_that_is_not_an_integer_is_a_value_error(uni_env, seed) -> None:
    with pytest.raises(ValueError, match="seed must be an integer"):
        uni_env.reset(seed=seed)


def test_integer_seeds_of_numpy_types_are_accepted(uni_env: CropRowEnv) -> None:
    _, info = uni_env.reset(seed=np.int64(7))
    assert info["episode_seed"] == 7


def test_unknown_reset_options_are_named(uni_env: CropRowEnv) -> None:
    with pytest.raises(ValueError, match=r"unknown reset options \['stat'\]; allowed keys"):
        uni_env.reset(seed=0, options={"stat": 1})
    uni_env.reset(seed=0, options={})  # empty options: fine


@pytest.mark.parametrize("name", ["IBVS", "RIBVS", "UVC"])
def test_controllers_never_output_or_store_a_non_finite_omega(name: str) -> None:

    ctrl = getattr(baselines, name)()
    rng = np.random.default_rng(0)
    for _ in range(300):
        big = rng.choice([1e308, -1e308, 1e200, -1e300, 3e307])
        obs = np.array([big, 10.0 * rng.uniform(-1e307, 1e307), rng.uniform(-3, 3), 1.0])
        obs[rng.integers(3)] = rng.choice([1e308, -1e308])
        action, _ = ctrl.predict(obs)
        assert np.isfinite(action).all(), obs
        assert np.isfinite(ctrl.state(0).omega)
    action, _ = ctrl.predict(np.array([10.0, 240.0, 0.05, 1.0]))
    assert np.isfinite(action).all() and action[0] != 0.0  # a sane frame still steers


def test_episode_start_of_the_wrong_length_says_what_was_expected() -> None:

    with pytest.raises(ValueError, match=r"one flag per observation \(3\).*got 2"):
        baselines.IBVS().predict(np.zeros((3, 4)), episode_start=np.array([True, False]))


def test_an_image_size_over_the_limit_is_an_error_before_any_episode(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(runner, "run_job", lambda *a, **k: pytest.fail("an episode ran"))
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "--image-size", "100000", "100000", "--no-progress"])
    assert exc.value.code == 2
    assert f"[8, {MAX_IMAGE_SIDE}]" in capsys.readouterr().err
    with pytest.raises(ValueError, match="image_size"):
        CropRowEnv("nominal", image_size=(MAX_IMAGE_SIDE + 1, 64), dynamics="kinematic")


@pytest.mark.parametrize("spec", [":X", "baselines:", " :IBVS", "baselines:IBVS."])
def test_a_spec_without_module_or_name_is_named(spec: str) -> None:
    from crowrow_env.study.evaluation import resolve

    with pytest.raises(ValueError, match=re.escape(repr(spec))):
        resolve(spec)
