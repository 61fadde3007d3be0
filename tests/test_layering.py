"""The package's layers import one way: sim -> vision -> the task -> study.

Every import statement of every module is read with ``ast`` (function-level and
conditional imports too) and checked against the rules:

* ``crowrow_env.sim``: nothing of crowrow_env outside ``sim``;
* ``crowrow_env.vision``: only ``sim`` and ``vision``;
* the task (the modules at the package's top: env, task, row_task, episode,
  observations, actions, rewards, scenario, dynamics, registration, ...): no ``study``;
* nothing in crowrow_env imports ``agents`` or ``baselines`` (policies are named by spec
  strings and resolved at run time with importlib);
* ``baselines``: only ``crowrow_env.vision.camera`` from crowrow_env.

``crowrow_env/__main__.py`` is the command-line entry point (``python -m crowrow_env``)
and may import the study's CLI.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ENTRY_POINTS = {"crowrow_env.__main__"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(source: str, module: str, is_package: bool = False) -> set[str]:
    """Every module named by an import in ``source`` (relative imports resolved;
    ``from a import b`` gives ``a`` and ``a.b``, since ``b`` may be a module)."""
    found: set[str] = set()
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*up, base] if base else up)
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names if a.name != "*")
    return found


def _inside(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def _is_module(name: str) -> bool:
    path = REPO.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def layer(module: str) -> str:
    """``sim``, ``vision``, ``study``, ``task`` (crowrow_env's top), or the package."""
    if module.startswith("crowrow_env."):
        second = module.split(".")[1]
        if second in ("sim", "vision", "study"):
            return second
        return "task"
    if module == "crowrow_env":
        return "task"
    return module.split(".")[0]


#: What each layer of crowrow_env may import from crowrow_env.
ALLOWED = {"sim": {"sim"}, "vision": {"sim", "vision"}, "task": {"sim", "vision", "task"},
           "study": {"sim", "vision", "task", "study"}}
#: What baselines may import from crowrow_env: the camera model (``from
#: crowrow_env.vision import camera`` also names its parents, which is fine).
BASELINE_ALLOWED = {"crowrow_env.vision.camera"}


def violations(module: str, names: set[str]) -> list[str]:
    """The imports of ``module`` that break a rule, as readable lines."""
    own = layer(module)
    ours = {n for n in names
            if any(_inside(n, top) for top in ("crowrow_env", "agents", "baselines"))
            and (_is_module(n) or "." not in n)}  # ``from m import attribute``: m counts
    bad = []
    for name in sorted(ours):
        target = layer(name)
        if _inside(module, "crowrow_env"):
            if target in ("agents", "baselines"):
                bad.append(f"{module} imports {name}: crowrow_env never imports policies")
            elif module not in ENTRY_POINTS and target not in ALLOWED[own]:
                bad.append(f"{module} ({own}) imports {name} ({target})")
        elif own == "baselines" and _inside(name, "crowrow_env"):
            parent_of_allowed = any(_inside(a, name) for a in BASELINE_ALLOWED & ours)
            if name not in BASELINE_ALLOWED and not parent_of_allowed:
                bad.append(f"{module} imports {name}: baselines take only the camera model")
    return bad


def _sources() -> list[Path]:
    return sorted(p for top in ("crowrow_env", "baselines")
                  for p in (REPO / top).rglob("*.py") if "__pycache__" not in p.parts)


def test_the_tree_has_the_layers() -> None:
    layers = {layer(module_name(p)) for p in _sources()}
    assert {"sim", "vision", "task", "study", "baselines"} <= layers
    for required in ("crowrow_env.sim.world", "crowrow_env.vision.camera", "crowrow_env.env",
                     "crowrow_env.scenario", "crowrow_env.study.cli", "crowrow_env.task",
                     "crowrow_env.row_task", "crowrow_env.episode", "crowrow_env.actions",
                     "crowrow_env.observations", "crowrow_env.vision.sensing"):
        assert _is_module(required), required


def test_imports_run_one_way() -> None:
    bad = []
    for path in _sources():
        module = module_name(path)
        names = imports(path.read_text(encoding="utf-8"), module,
                        path.name == "__init__.py")
        bad += violations(module, names)
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(("module", "source", "expect"), [
    ("crowrow_env.sim.world", "def f():\n    from crowrow_env.vision import render\n",
     "crowrow_env.vision.render (vision)"),
    ("crowrow_env.vision.render", "import crowrow_env.env\n", "crowrow_env.env (task)"),
    ("crowrow_env.env", "if True:\n    from crowrow_env.study.harness import wrap_angle\n",
     "crowrow_env.study.harness (study)"),
    ("crowrow_env.study.evaluation", "import baselines\n", "never imports policies"),
    ("crowrow_env.rewards", "from agents import ppo\n", "never imports policies"),
    ("baselines.controller", "from crowrow_env.sim.field import Field\n",
     "only the camera model"),
    ("crowrow_env.sim.field", "from .. import scenario\n", "crowrow_env.scenario (task)"),
    ("baselines.ribvs", "import crowrow_env\n", "only the camera model"),
])
def test_the_check_catches_an_upward_import(module: str, source: str, expect: str) -> None:
    bad = violations(module, imports(source, module))
    assert any(expect in b for b in bad), bad


def test_allowed_imports_pass() -> None:
    ok = [("baselines.controller", "from crowrow_env.vision.camera import CameraModel\n"),
          ("crowrow_env.study.cli", "from crowrow_env.scenario import available_scenarios\n"),
          ("crowrow_env.env", "from crowrow_env.sim.kinematics import wrap_angle\n"),
          ("crowrow_env.study.evaluation", "import importlib\nimportlib.import_module('x')\n")]
    for module, source in ok:
        assert violations(module, imports(source, module)) == [], (module, source)
