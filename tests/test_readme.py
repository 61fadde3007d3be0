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


# --------------------------------------------------------------------------- the docs
ROOT = README.parent
DOCS = sorted((ROOT / "docs").glob("*.md"))


def _slug(heading: str) -> str:
    """GitHub's anchor for a Markdown heading: lower case, punctuation dropped, spaces to -."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_docs_links_and_anchors_resolve() -> None:
    """Every relative link of README.md and docs/*.md names a file of the repository, and
    every #anchor a heading of the linked page."""
    pages = [README, *DOCS]
    assert len(DOCS) >= 7, [p.name for p in DOCS]
    anchors = {p: {_slug(h) for h in re.findall(r"^#+ (.*)$", p.read_text("utf-8"), re.M)}
               for p in pages}
    broken = []
    for page in pages:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text("utf-8")):
            if target.startswith(("http://", "https://")):
                continue
            path, _, anchor = target.partition("#")
            linked = (page.parent / path).resolve() if path else page
            if not linked.exists():
                broken.append(f"{page.name}: {target} (no such file)")
            elif anchor and linked.suffix == ".md" and anchor not in anchors.get(linked, set()):
                broken.append(f"{page.name}: {target} (no such heading)")
    assert not broken, broken


NEEDLES = ("../shared", "/work/shared", "shared/MATH", "MATH.md", "shared/vectors")


def _pointers_outside(folders: tuple[str, ...], files: tuple[str, ...] = ()) -> list[str]:
    """'path: needle' for every text file under ``folders`` (and each of ``files``) that
    names a place outside the repository (a ``shared/`` folder or MATH.md)."""
    paths = [p for f in folders for p in sorted((ROOT / f).rglob("*"))]
    paths += [ROOT / f for f in files]
    offenders = []
    for path in paths:
        suffixes = (".py", ".md", ".yaml", ".toml", ".txt", ".json", "")
        if not path.is_file() or path.suffix not in suffixes or path == Path(__file__).resolve():
            continue
        text = path.read_text("utf-8", errors="replace")
        offenders += [f"{path.relative_to(ROOT)}: {n}" for n in NEEDLES if n in text]
    return offenders


def test_docs_and_code_stand_alone() -> None:
    """No doc, module, benchmark or config points outside the repository: the conventions
    and the Jacobians are in docs/math.md."""
    offenders = _pointers_outside(
        ("crowrow_env", "baselines", "agents", "benchmarks", "experiments", "configs", "docs",
         ".ci"),
        ("README.md", "pyproject.toml", "setup.py"))
    assert not offenders, offenders


def test_tests_stand_alone() -> None:
    offenders = _pointers_outside(("tests",))
    assert not offenders, offenders


def test_docs_name_the_command_beside_each_table() -> None:
    """Every table of the measurement pages has a command that regenerates it in its
    section, above it (`crowrow ...` or `python ...`)."""
    missing = []
    measured = ("study.md", "perception.md", "world.md", "performance.md")
    for page in [p for p in DOCS if p.name in measured]:
        lines = page.read_text("utf-8").splitlines()
        for k, line in enumerate(lines):
            if not line.lstrip().startswith("|---"):
                continue
            above = []
            for prev in reversed(lines[:k]):
                above.append(prev)
                if re.match(r"^#{1,3} ", prev):
                    break
            if not re.search(r"`(taskset -c [0-9,]+\s)?(crowrow|python)\s", "\n".join(above)):
                missing.append(f"{page.name}:{k}: {lines[k - 1][:60]}")
    assert not missing, missing
