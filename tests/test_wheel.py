"""The wheel test: build a wheel, install it into a fresh venv, use it from outside the repo.

It checks what an editable install cannot: that the wheel holds everything the code
loads (the named scenarios of ``configs/``, the robot URDF) and that the installed
package and its ``crowrow`` console script work with no source checkout in reach.

The fresh venv gets no dependencies of its own: a ``.pth`` file puts the running
interpreter's site-packages (numpy, pybullet, torch, ...) after its own, so the only
``crowrow_env`` it can import is the installed wheel, which the test asserts.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

pytestmark = pytest.mark.wheel

REPO = Path(__file__).resolve().parents[1]
#: What the build reads (copied, so that building writes nothing into the checkout).
SOURCES = ("pyproject.toml", "setup.py", "README.md", "crowrow_env", "baselines", "agents",
           "configs")

PROBE = """
import pathlib, sys
import gymnasium as gym
import numpy as np
import crowrow_env
from crowrow_env.scenario import SCENARIO_DIR, available_scenarios
print("MODULE", pathlib.Path(crowrow_env.__file__).resolve())
print("SCENARIOS", " ".join(available_scenarios()))
from agents.config import load_config
from crowrow_env.scenario import load_scenario
print("EXTENDS", load_scenario("fast").v_d, load_config("ppo_features").n_envs)
env = gym.make("crowrow_env:CropRow-v0")
obs, info = env.reset(seed=0)
obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
assert np.all(np.isfinite(obs)) and np.isfinite(r), (obs, r)
print("STEP", obs.shape, float(info["t"]))
env.close()
"""


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["MPLBACKEND"] = "Agg"
    return env


def _run(cmd: list[str], cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, env=_clean_env(), capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, (f"{cmd} exited {proc.returncode}\nstdout:\n"
                                  f"{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}")
    return proc


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the freshly built wheel installed (and the current deps visible)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        elif path.is_file():
            shutil.copy2(path, src / name)
    dist = tmp / "dist"
    dist.mkdir()
    # The PEP 517 backend of pyproject.toml, without build isolation (no network).
    _run([sys.executable, "-c", "import sys; from setuptools import build_meta as b; "
          f"print(b.build_wheel({str(dist)!r}))"], cwd=src)
    (wheel,) = dist.glob("crowrow_env-*.whl")
    root = tmp / "venv"
    venv.EnvBuilder(with_pip=False, symlinks=os.name != "nt").create(root)
    py = root / ("Scripts" if os.name == "nt" else "bin") / "python"
    where = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    purelib = Path(_run([str(py), "-c", where], cwd=tmp).stdout.strip())
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"],
            *site.getsitepackages()}
    (purelib / "_crowrow_test_deps.pth").write_text(
        "\n".join(sorted(p for p in deps if Path(p).is_dir())) + "\n", encoding="utf-8")
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
          "--no-index", str(wheel)], cwd=tmp)
    return root


def test_wheel_ships_configs_and_runs_outside_the_repo(wheel_venv: Path,
                                                       tmp_path: Path) -> None:
    bindir = wheel_venv / ("Scripts" if os.name == "nt" else "bin")
    work = tmp_path / "user"
    work.mkdir()
    proc = _run([str(bindir / "python"), "-c", PROBE], cwd=work)
    lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines() if " " in line)
    module = Path(lines["MODULE"])
    assert module.is_relative_to(wheel_venv.resolve()), module  # the wheel, not the checkout
    assert not module.is_relative_to(REPO), module
    scenarios = lines["SCENARIOS"].split()
    shipped = sorted(p.stem for p in (REPO / "configs" / "scenarios").glob("*.yaml"))
    assert scenarios == shipped and "paper" in scenarios and "nominal" in scenarios
    assert lines["STEP"].startswith("(4,)")
    assert lines["EXTENDS"] == "2.5 4"  # fast extends paper, ppo_features base/features.yaml

    out = work / "paper"
    proc = _run([str(bindir / "crowrow"), "reproduce", "--seeds", "1", "--duration", "2",
                 "--out", str(out), "--no-progress"], cwd=work, timeout=180)
    for name in ("table1.md", "table1.json", "fig6.png", "fig7.png", "fig8.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert "pybullet build time" not in proc.stdout
