"""The Ray backend: one Ray task per episode, the same results as the local backend,
retries of a failed or lost worker's episode, and Ctrl-C (``--backend ray`` without Ray:
tests/study/test_cli.py).

One local Ray (``num_cpus=2``) serves the whole module. Its workers find this module
(the test policies below) on the driver's working directory, which Ray puts on their
``sys.path``; ``ATTEMPTS_ENV`` tells them where to count their attempts."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

ray = pytest.importorskip("ray")

from crowrow_env.study.leaderboard import run_leaderboard  # noqa: E402
from crowrow_env.study.ray_backend import RayBackend  # noqa: E402
from crowrow_env.study.reproduce import run_study  # noqa: E402
from crowrow_env.study.runner import EpisodeJob, RunInterrupted, run_jobs  # noqa: E402

#: The environment variable naming the folder where the test policies count attempts.
ATTEMPTS_ENV = "CROWROW_TEST_ATTEMPTS_DIR"

#: A short kinematic episode (0.2 s simulated, geometry features).
FAST_KW = {"scenario": "nominal", "scenario_overrides": {"duration": 0.2},
           "dynamics": "kinematic", "feature_source": "geometry"}


def _count_attempt(name: str) -> None:
    with open(Path(os.environ[ATTEMPTS_ENV]) / name, "a", encoding="utf-8") as fh:
        fh.write(f"{os.getpid()}\n")


def _raises(env, **kwargs):  # noqa: ANN001, ANN202 - a policy factory that fails
    _count_attempt("raises")
    raise RuntimeError("boom on the worker")


def _exits(env, **kwargs):  # noqa: ANN001, ANN202 - kills its worker process
    _count_attempt("exits")
    os._exit(3)


def _sleeps_counted(env, **kwargs):  # noqa: ANN001, ANN202 - counts, then hangs
    _count_attempt("sleeps")
    time.sleep(120.0)
    raise RuntimeError("not stopped by the bound")


def _sleeps(env, **kwargs):  # noqa: ANN001, ANN202 - holds its worker for 120 s
    time.sleep(120.0)
    raise RuntimeError("not cancelled")


@pytest.fixture(scope="module")
def attempts_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("attempts")


@pytest.fixture(scope="module", autouse=True)
def local_ray(attempts_dir: Path) -> Iterator[None]:
    """One local Ray of 2 CPUs for the module, shut down at its end. Ray gives its
    raylet 30 s to register: on a loaded machine the start is tried up to 3 times."""
    for attempt in range(3):
        try:
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
                     logging_level="warning",
                     runtime_env={"env_vars": {ATTEMPTS_ENV: str(attempts_dir)}})
            break
        except Exception:  # "The current node timed out during startup"
            ray.shutdown()
            if attempt == 2:
                raise
    yield
    ray.shutdown()


def _attempts(attempts_dir: Path, name: str) -> int:
    path = attempts_dir / name
    return len(path.read_text().split()) if path.exists() else 0


# ----------------------------------------------------------------- the same results
TINY = {
    "seeds": 2, "miscalibrate": "camera",
    "tracks": {"features": {
        "description": "geometry features, PyBullet",
        "env": {"obs_type": "features", "feature_source": "geometry",
                "dynamics": "pybullet"},
        "scenarios": ["paper", "nominal"],
        "policies": ["baselines:RIBVS", "agents:PPOFeatures[0]"],  # one run: tiny
        "reference": "baselines:RIBVS"}},
    "quick": {"seeds": 2, "duration": 1.0, "scenarios": {"features": ["paper", "nominal"]}},
}


def _without_costs(table: dict) -> dict:
    """The table less what depends on the machine: times, CPU seconds, the backend."""
    table = json.loads(json.dumps(table))
    for key in ("elapsed_s", "episode_cpu_s", "workers", "backend"):
        table.pop(key)
    for track in table["tracks"].values():
        for cell in track["scenarios"].values():
            for pol in cell["policies"].values():
                for ep in pol["episodes"]:
                    assert ep.pop("cpu_s") > 0
    return table


def test_a_small_leaderboard_on_ray_equals_the_local_one(tmp_path: Path) -> None:
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    local = run_leaderboard(cfg, quick=True, workers=1, out=tmp_path / "local",
                            progress=False)
    backend = RayBackend(max_retries=0)
    on_ray = run_leaderboard(cfg, quick=True, out=tmp_path / "ray", progress=False,
                             backend=backend)
    assert on_ray["backend"] == "ray" and on_ray["workers"] == 2
    assert local["backend"] == "local" and local["workers"] == 1
    assert not local["errors"] and not on_ray["errors"]
    assert on_ray["episodes"] == local["episodes"] == 2 * 2 * 2
    assert _without_costs(on_ray) == _without_costs(local)
    written = json.loads((tmp_path / "ray" / "leaderboard.json").read_text())
    assert _without_costs(written) == _without_costs(local)
    # the per-scenario tables of leaderboard.md, all but the line of times
    md = [(tmp_path / d / "leaderboard.md").read_text().splitlines()[3:]
          for d in ("local", "ray")]
    assert md[0] == md[1]
    eps = local["tracks"]["features"]["scenarios"]["paper"]["policies"]["RIBVS"]["episodes"]
    assert eps[0]["metrics"] != eps[1]["metrics"]  # the seeds do differ


# ----------------------------------------------------------------------- failures
def test_an_episode_that_raises_is_retried_then_recorded_in_errors(
        attempts_dir: Path) -> None:
    table = run_study(policies=("tests.study.test_ray_backend:_raises", "baselines:UVC"),
                      scenario="nominal", n_seeds=1, duration=0.2,
                      feature_source="geometry", dynamics="kinematic", out=None,
                      progress=False, backend=RayBackend(max_retries=1))
    assert _attempts(attempts_dir, "raises") == 2  # the first attempt and one retry
    (err,) = table["errors"]
    assert err["spec"] == "tests.study.test_ray_backend:_raises"
    assert err["error"].startswith("RuntimeError: boom on the worker (after 2 attempt(s)")
    assert table["controllers"]["UVC"]["metrics"]["rmse_x_v"]["n"] == 1


def test_a_lost_worker_is_retried_then_recorded_and_the_others_go_on(
        attempts_dir: Path) -> None:
    jobs = [EpisodeJob("tests.study.test_ray_backend:_exits", FAST_KW, 1_000_000),
            EpisodeJob("baselines:RIBVS", FAST_KW, 1_000_000)]
    seen = []
    out = run_jobs(jobs, backend=RayBackend(max_retries=1), progress=False,
                   on_error=seen.append)
    assert [o.job for o in out] == jobs
    assert _attempts(attempts_dir, "exits") == 2
    assert not out[0].ok and seen == [out[0]]
    assert out[0].error.startswith("WorkerCrashedError")
    assert "(after 2 attempt(s) on Ray)" in out[0].error
    assert out[1].ok and out[1].result.steps == 20


def test_ctrl_c_cancels_the_outstanding_tasks_and_keeps_the_finished(
        attempts_dir: Path) -> None:
    jobs = [EpisodeJob("tests.study.test_ray_backend:_raises", FAST_KW, 1_000_000),
            EpisodeJob("tests.study.test_ray_backend:_sleeps", FAST_KW, 1_000_000),
            EpisodeJob("tests.study.test_ray_backend:_sleeps", FAST_KW, 1_000_001)]

    def ctrl_c(outcome: object) -> None:
        raise KeyboardInterrupt

    t0 = time.perf_counter()
    with pytest.raises(RunInterrupted) as stop:
        run_jobs(jobs, backend=RayBackend(max_retries=0), progress=False, on_error=ctrl_c)
    assert [o.job for o in stop.value.outcomes] == jobs[:1]
    assert stop.value.missing == jobs[1:]
    # the sleepers were cancelled: both CPUs are free again well before their 120 s
    (after,) = run_jobs([EpisodeJob("baselines:UVC", FAST_KW, 1_000_000)],
                        backend=RayBackend(), progress=False)
    assert after.ok
    assert time.perf_counter() - t0 < 60.0


def test_an_episode_past_the_bound_is_a_timeout_and_not_retried(attempts_dir: Path) -> None:
    """``episode_timeout`` on Ray: the hung episode is ``EpisodeTimeout`` after one
    attempt (a hung policy would hang again), the other episode runs."""
    jobs = [EpisodeJob("tests.study.test_ray_backend:_sleeps_counted", FAST_KW, 1_000_000),
            EpisodeJob("baselines:UVC", FAST_KW, 1_000_000)]
    # the bound leaves a loaded machine room for a real episode's start (a Ray worker's
    # imports) while the sleeper's 120 s are far past it
    out = run_jobs(jobs, backend=RayBackend(max_retries=2, episode_timeout=20.0),
                   progress=False, on_error=lambda o: None)
    assert out[0].error.startswith("EpisodeTimeout: episode tests.study.test_ray_backend:"
                                   "_sleeps_counted seed 1000000 did not return within 20 s")
    assert _attempts(attempts_dir, "sleeps") == 1
    assert out[1].ok, out[1].error


def test_sigterm_stops_the_tasks_as_ctrl_c_does() -> None:
    """SIGTERM to this process while the driver waits: the outstanding tasks are
    stopped and RunInterrupted holds the finished episode, as for Ctrl-C. (The test's
    own handler, which fails the test, is what a SIGTERM would otherwise meet.)"""
    import signal

    from crowrow_env.study.signals import StopRequested

    def reached_default(signum, frame):  # noqa: ANN001, ANN202
        raise AssertionError("SIGTERM was not handled by the backend")

    jobs = [EpisodeJob("baselines:UVC", FAST_KW, 1_000_000),
            EpisodeJob("tests.study.test_ray_backend:_sleeps", FAST_KW, 1_000_000)]
    seen = []

    def sigterm_after_first(outcome: object) -> None:
        seen.append(outcome)
        os.kill(os.getpid(), signal.SIGTERM)

    class Stream(RayBackend):  # calls back after each outcome, as a consumer would
        def imap_unordered(self, fn, items):  # noqa: ANN001, ANN202
            for i, o in super().imap_unordered(fn, items):
                yield i, o
                sigterm_after_first(o)

    previous = signal.signal(signal.SIGTERM, reached_default)
    try:
        with pytest.raises(RunInterrupted) as stop:
            run_jobs(jobs, backend=Stream(max_retries=0), progress=False)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert isinstance(stop.value.__cause__, StopRequested)
    assert stop.value.__cause__.signum == signal.SIGTERM
    assert [o.job for o in stop.value.outcomes] == jobs[:1] and len(seen) == 1


# ------------------------------------------------------------------ arguments
def test_the_backend_checks_its_arguments() -> None:
    with pytest.raises(ValueError, match="num_cpus"):
        RayBackend(num_cpus=0)
    with pytest.raises(ValueError, match="max_retries"):
        RayBackend(max_retries=-1)
