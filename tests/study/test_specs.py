"""``crowrow_env.study.specs``: what a policy spec may name, refused before any episode,
the registry of spec prefixes, and what ``predict`` must return."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import crowrow_env  # noqa: F401  (registers the ids)
from crowrow_env.study import specs
from crowrow_env.study.cli import main
from crowrow_env.study.evaluation import run_episode
from crowrow_env.study.specs import (
    SPEC_PREFIXES,
    check_policy,
    policy_action,
    resolve,
    resolve_policy,
    spec_prefix,
)

FAST = ["--seeds", "1", "--duration", "1", "--dynamics", "kinematic",
        "--feature-source", "geometry", "--workers", "1", "--no-progress"]
KIN = {"scenario": "paper", "dynamics": "kinematic", "feature_source": "geometry",
       "scenario_overrides": {"duration": 0.2}}


def factory(env, **kwargs):  # noqa: ANN001, ANN201 - a policy factory
    from baselines import UVC

    return UVC.from_env(env, **kwargs)


def no_argument():  # noqa: ANN201 - not a factory: it does not take the env
    return None


class NoFromEnv:
    pass


class ReturnsNone:
    """A policy whose predict returns None (a forgotten ``return``)."""

    @classmethod
    def from_env(cls, env: Any) -> ReturnsNone:
        return cls()

    def predict(self, *args: Any, **kwargs: Any) -> None:
        return None


class ReturnsNoAction(ReturnsNone):
    def predict(self, *args: Any, **kwargs: Any) -> tuple[None, None]:  # type: ignore[override]
        return None, None


@pytest.mark.parametrize(("spec", "message"), [
    ("os:system", "'os:system' names a builtin callable, not a policy"),
    ("builtins:exec", "'builtins:exec' names a builtin callable, not a policy"),
    ("builtins:input", "'builtins:input' names a builtin callable, not a policy"),
    ("numpy:sin", "names a ufunc, not a policy"),
    ("tests.study.test_specs:NoFromEnv", "names the class NoFromEnv, which has no from_env"),
    ("tests.study.test_specs:no_argument", "signature () does not take the env"),
    ("collections:OrderedDict", "names the class OrderedDict, which has no from_env"),
])
def test_what_is_no_policy_is_refused(spec: str, message: str) -> None:
    with pytest.raises(ValueError, match="^.*$") as exc:
        resolve_policy(spec)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_policies_and_factories_are_accepted() -> None:
    from baselines import RIBVS

    assert resolve_policy("baselines:RIBVS") is RIBVS
    assert resolve_policy("tests.study.test_specs:factory") is factory
    assert check_policy(functools.partial(factory, omega_max=0.5), "p") is not None
    assert check_policy(lambda env: None, "lambda") is not None
    env = gym.make("crowrow_env:CropRow-Paper-Features-v1", **KIN)
    res = run_episode(env, functools.partial(factory, omega_max=0.5), seed=0)
    assert res.steps == 20
    env.close()


@pytest.mark.parametrize("spec", ["os:system", "builtins:exec", "builtins:input"])
def test_builtins_fail_before_any_episode(spec: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", spec, *FAST, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a policy" in err
    assert not out.exists()


def test_a_module_that_raises_at_import_fails_in_one_line(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "broken_policy_mod.py").write_text("x = 1 / 0\n")
    (tmp_path / "exiting_policy_mod.py").write_text("import sys\nsys.exit(3)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ValueError, match=r"'broken_policy_mod:P': importing "
                                         r"'broken_policy_mod' raised ZeroDivisionError"):
        resolve_policy("broken_policy_mod:P")
    with pytest.raises(ValueError, match="raised SystemExit"):
        resolve_policy("exiting_policy_mod:P")
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "broken_policy_mod:P", *FAST, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ZeroDivisionError" in err
    assert not out.exists()


def test_a_registered_prefix_resolves_its_specs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(specs, "SPEC_PREFIXES", dict(SPEC_PREFIXES))
    seen = []

    @spec_prefix("fake")
    def fake(rest: str) -> Any:
        seen.append(rest)
        return factory

    assert resolve("fake:some/path.zip") is factory and seen == ["some/path.zip"]
    assert resolve_policy("fake:x") is factory
    with pytest.raises(ValueError, match="identifier"):
        spec_prefix("not a prefix")


@pytest.mark.parametrize(("policy", "message"), [
    (ReturnsNone, "predict returned None, not a pair (action, state)"),
    (ReturnsNoAction, "predict returned no action (None)"),
])
def test_predict_returning_none_names_the_cause(policy: type, message: str) -> None:
    env = gym.make("crowrow_env:CropRow-Paper-Features-v1", **KIN)
    with pytest.raises(ValueError) as exc:
        run_episode(env, policy, seed=0)
    assert message in str(exc.value) and policy.__name__ in str(exc.value)
    env.close()


def test_policy_action_checks_shape_and_dtype() -> None:
    out = policy_action((np.array([0.5]), None), (1,), "p")
    assert out.dtype == np.float32 and out.shape == (1,)
    assert policy_action((0.5, None), (1,), "p").shape == (1,)
    with pytest.raises(ValueError, match=r"shape \(2,\), the env's action has shape \(1,\)"):
        policy_action((np.zeros(2), None), (1,), "p")
    with pytest.raises(ValueError, match="dtype <U3"):
        policy_action((np.array(["abc"]), None), (1,), "p")
    with pytest.raises(ValueError, match="a list, not a pair"):
        policy_action([1.0], (1,), "p")
