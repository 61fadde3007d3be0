"""Static typing: the ``mypy --strict`` subset is the same in pyproject.toml, .ci/run and
docs/policies.md, it passes, and every ``type: ignore`` in baselines/ and crowrow_env/
names its error code and a reason."""

from __future__ import annotations

import importlib.util
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

REPO = Path(__file__).resolve().parents[1]


def _subset() -> list[str]:
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["mypy"]
    assert cfg["strict"] is True
    return list(cfg["files"])


def test_the_subset_is_named_alike_in_pyproject_ci_and_docs() -> None:
    ci = (REPO / ".ci" / "run").read_text().replace("\\\n", " ")
    (line,) = [ln for ln in ci.splitlines() if "mypy" in ln and not ln.startswith("#")]
    words = shlex.split(line)
    assert words[:4] == ["python", "-m", "mypy", "--strict"]
    assert words[4:] == _subset()
    docs = (REPO / "docs" / "policies.md").read_text()
    for path in _subset():
        assert f"`{path}`" in docs, path


def test_every_type_ignore_has_a_code_and_a_reason() -> None:
    bad = []
    for root in ("baselines", "crowrow_env"):
        for path in sorted((REPO / root).rglob("*.py")):
            rel = path.relative_to(REPO).as_posix()
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if "type: ignore" in line and not re.search(
                        r"# type: ignore\[[a-z-]+(, *[a-z-]+)*\]  # \S", line):
                    bad.append(f"{rel}:{n}: {line.strip()}")
    assert not bad, "\n".join(bad)


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("mypy") is None, reason="mypy not installed")
def test_mypy_strict_passes_on_the_subset() -> None:
    run = subprocess.run([sys.executable, "-m", "mypy", "--strict", *_subset()], cwd=REPO,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
