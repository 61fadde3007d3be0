"""The README's Python quickstart runs as written (with a short episode).

The test extracts the README's one ```python block and executes it, with
``gymnasium.make`` wrapped so that every env it makes gets a 2 s scenario duration
(``scenario_overrides={"duration": 2.0}``) instead of the scenario's 60 s.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import gymnasium as gym
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    """The bodies of the ```python fenced blocks of a Markdown text, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_readme_has_one_python_quickstart() -> None:
    blocks = python_blocks(README.read_text(encoding="utf-8"))
    assert len(blocks) == 1, f"expected one ```python block in README.md, found {len(blocks)}"
    code = blocks[0]
    assert "gym.make(" in code and "evaluate_policy(" in code and ".predict(" in code
    assert len(code.strip().splitlines()) <= 20, "the quickstart should stay about 15 lines"


@pytest.mark.xfail(
    strict=False,
    reason="needs a baseline's from_env to accept a gym.make-wrapped env and to re-read "
           "the nominal camera on episode_start (being built); today from_env(env) raises "
           "AttributeError on the OrderEnforcing wrapper",
)
def test_readme_quickstart_runs(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    code = python_blocks(README.read_text(encoding="utf-8"))[0]
    made: list[gym.Env] = []
    real_make = gym.make

    def short_make(env_id: str, **kwargs: object) -> gym.Env:
        overrides = dict(kwargs.pop("scenario_overrides", None) or {})  # type: ignore[arg-type]
        overrides["duration"] = 2.0
        env = real_make(env_id, scenario_overrides=overrides, **kwargs)
        made.append(env)
        return env

    monkeypatch.setattr(gym, "make", short_make)
    namespace: dict[str, object] = {"__name__": "readme_quickstart"}
    try:
        exec(compile(code, str(README), "exec"), namespace)  # noqa: S102
    finally:
        for env in made:
            env.close()
    assert made, "the quickstart made no env"
    # the plain loop ran one whole episode, to its end, with the bound baseline
    info = namespace["info"]
    assert isinstance(info, dict) and "is_success" in info
    assert info["t"] == pytest.approx(2.0, abs=0.02) or namespace["terminated"]
    assert "cross-track" in capsys.readouterr().out
    # SB3's evaluate_policy returned finite statistics of the episode returns
    mean, std = namespace["mean"], namespace["std"]
    assert math.isfinite(float(mean)) and math.isfinite(float(std)) and float(std) >= 0.0
