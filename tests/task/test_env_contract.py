"""CropRowEnv's contract lives in its class docstring, and the class stays small."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

from crowrow_env.env import CropRowEnv

REPO = Path(__file__).resolve().parents[2]


def test_the_class_docstring_holds_the_contract() -> None:
    doc = inspect.getdoc(CropRowEnv) or ""
    for section in ("**Action Space**", "**Observation Space**", "**Episode End**",
                    "**Seeds**", "Args:"):
        assert section in doc, section
    args = doc.split("Args:", 1)[1]
    params = [p for p in inspect.signature(CropRowEnv.__init__).parameters if p != "self"]
    missing = [p for p in params if f"{p}:" not in args]
    assert not missing, f"parameters without an Args entry: {missing}"


def test_the_env_class_is_at_most_300_lines_and_no_task_module_over_400() -> None:
    tree = ast.parse((REPO / "crowrow_env" / "env.py").read_text(encoding="utf-8"))
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "CropRowEnv")
    assert cls.end_lineno is not None and cls.end_lineno - cls.lineno + 1 <= 300
    # the task layer: the modules at the package's top
    long = {str(p.relative_to(REPO)): n for p in sorted((REPO / "crowrow_env").glob("*.py"))
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 400}
    assert not long, long
