"""Bad input gets a clear error, and no run loses its results.

Each test here failed before the hardening it checks: a bad ``--out`` found only after
every episode, non-atomic writes, stale outputs beside a new table, Ctrl-C losing the
finished episodes, and the scenario / action / seed cases of docs/reliability.md.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import jsonschema
import pytest

from crowrow_env.study import runner
from crowrow_env.study.cli import main
from crowrow_env.study.outputs import (
    OutputDirError,
    OutputSet,
    atomic_savefig,
    atomic_write_text,
    check_out_dir,
)
from crowrow_env.study.reproduce import TABLE1_SCHEMA, run_study, write_outputs

ROOT = Path(__file__).resolve().parents[2]
#: The cheapest real episodes: exact geometry, the lagged unicycle, 1 s.
CHEAP = ["--seeds", "1", "--duration", "1", "--feature-source", "geometry",
         "--dynamics", "kinematic", "--workers", "1", "--no-progress"]


# ------------------------------------------------------------------ --out, checked first
@pytest.mark.parametrize("command", ["reproduce", "evaluate", "sweep", "leaderboard"])
@pytest.mark.parametrize("kind", ["file", "under_file", "unwritable"])
def test_bad_out_is_a_usage_error_before_any_episode(
        command: str, kind: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "afile").write_text("x")
    out = {"file": tmp_path / "afile", "under_file": tmp_path / "afile" / "sub",
           "unwritable": Path("/proc/crowrow-not-writable")}[kind]

    def no_episode(*a: object, **k: object) -> None:
        raise AssertionError("an episode ran before --out was checked")

    monkeypatch.setattr(runner, "run_job", no_episode)
    argv = [command, "--out", str(out), "--no-progress"]
    if command != "leaderboard":
        argv += ["--seeds", "1", "--duration", "1"]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(out) in err[0] and "Traceback" not in err[0]


def test_check_out_dir_creates_a_missing_folder(tmp_path: Path) -> None:
    out = check_out_dir(tmp_path / "a" / "b")
    assert out.is_dir() and list(out.iterdir()) == []  # the probe file is gone
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputDirError, match="not a folder"):
        check_out_dir(tmp_path / "f")


# ------------------------------------------------------------------ atomic writes
def test_a_failed_write_keeps_the_previous_file_and_leaves_no_temp(tmp_path: Path) -> None:
    path = atomic_write_text(tmp_path / "t.json", '{"a": 1}')
    assert json.loads(path.read_text()) == {"a": 1}

    class Boom:
        def savefig(self, target: Path, **kw: object) -> None:
            Path(target).write_bytes(b"half a png")  # a write cut short ...
            raise KeyboardInterrupt  # ... by Ctrl-C

    (tmp_path / "f.png").write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        atomic_savefig(Boom(), tmp_path / "f.png", dpi=50)
    assert (tmp_path / "f.png").read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png", "t.json"]


def test_atomic_savefig_writes_a_png(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    fig = plt.figure()
    atomic_savefig(fig, tmp_path / "x.png", dpi=20)
    plt.close(fig)
    assert (tmp_path / "x.png").read_bytes()[:4] == b"\x89PNG"


# ------------------------------------------------------------------ one consistent set
def test_a_second_run_replaces_and_removes_the_previous_outputs(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")  # not a crowrow output: kept
    notes: list[str] = []
    table = run_study(("baselines:IBVS",), n_seeds=1, duration=1.0, feature_source="geometry",
                      dynamics="kinematic", workers=1, out=tmp_path, progress=False,
                      notes=notes)
    assert notes == []  # nothing was there before
    assert (tmp_path / "fig6.png").exists()
    outputs = OutputSet(tmp_path, ("table1.md", "table1.json", "fig6.png", "fig7.png",
                                   "fig8.png"))
    files = write_outputs(table, {}, tmp_path, outputs)  # a run without a trace
    assert sorted(p.name for p in files) == ["table1.json", "table1.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "table1.json",
                                                          "table1.md"]
    text = outputs.summary()
    assert "replaced table1.md, table1.json" in text
    assert "removed fig6.png, fig7.png, fig8.png" in text


# ------------------------------------------------------------------ Ctrl-C
def test_run_jobs_interrupted_keeps_the_finished_outcomes() -> None:
    jobs = [runner.EpisodeJob("baselines:IBVS", {}, s) for s in range(4)]

    class Stops:
        def imap_unordered(self, fn, items):  # noqa: ANN001, ANN202
            yield 2, runner.EpisodeOutcome(items[2], None, "x")
            raise KeyboardInterrupt

    with pytest.raises(runner.RunInterrupted) as exc:
        runner.run_jobs(jobs, backend=Stops(), progress=False)
    assert [o.job.seed for o in exc.value.outcomes] == [2]
    assert [j.seed for j in exc.value.missing] == [0, 1, 3]


@pytest.mark.skipif(threading.current_thread() is not threading.main_thread(),
                    reason="signal handlers are set in the main thread only")
def test_ctrl_c_while_the_consumer_works_is_raised_by_the_pool_loop() -> None:
    """A SIGINT that arrives while the consumer handles an outcome (the pool's generator
    suspended) does not raise wherever the main thread is: it is kept, and the pool's
    loop raises KeyboardInterrupt when it is next asked for an outcome, stopping the
    workers; the previous SIGINT handler is back afterwards."""
    kw = {"scenario": "nominal", "scenario_overrides": {"duration": 0.5},
          "dynamics": "kinematic"}
    jobs = [runner.EpisodeJob("baselines:UVC", kw, 1_000_000 + k) for k in range(6)]
    before = signal.getsignal(signal.SIGINT)
    stream = runner.LocalBackend(2).imap_unordered(runner.run_job, jobs)
    i, outcome = next(stream)
    assert outcome.ok
    os.kill(os.getpid(), signal.SIGINT)  # the consumer's turn: only recorded
    time.sleep(0.05)
    with pytest.raises(KeyboardInterrupt):
        next(stream)
    assert signal.getsignal(signal.SIGINT) is before


def _spawned_workers(pid: int) -> list[int]:
    """The pids of the spawned pool workers of process ``pid`` (Linux /proc)."""
    kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [int(k) for k in kids
            if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes()]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_the_workers_and_writes_an_incomplete_table(tmp_path: Path) -> None:
    """SIGINT to the parent alone, once the first episode has finished: the workers stop
    at once, the finished episodes are written as a table marked incomplete that names
    the missing ones, and the command exits 130 with one line, no traceback."""
    n = 12
    # 60 s PyBullet episodes on `nominal` (followed to the end, several CPU-seconds each):
    # on idle cores the study must not finish before the signal arrives
    cmd = [sys.executable, "-m", "crowrow_env", "reproduce", "baselines:IBVS",
           "--scenario", "nominal", "--seeds", str(n), "--duration", "60",
           "--feature-source", "geometry", "--dynamics", "pybullet", "--workers", "2",
           "--out", str(tmp_path)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                            cwd=ROOT)
    err = b""
    deadline = time.monotonic() + 400
    try:
        while not re.search(rb"\b[1-9]\d*/%d\b" % n, err):  # tqdm: k/12 episodes
            assert proc.poll() is None, err.decode(errors="replace")
            assert time.monotonic() < deadline, "no episode finished"
            err += os.read(proc.stderr.fileno(), 4096)
        workers = _spawned_workers(proc.pid)
        assert workers, "no worker processes found"
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        while any(Path(f"/proc/{w}").exists() for w in workers) and time.monotonic() - t0 < 30:
            time.sleep(0.1)
        stop_s = time.monotonic() - t0  # the workers' episodes run on: not awaited
        out, rest = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    err += rest
    text = err.decode(errors="replace")
    assert proc.returncode == 130, text
    assert stop_s < 10, f"the workers took {stop_s:.1f} s to stop"
    assert "Traceback" not in text, text
    assert "interrupted" in text.strip().splitlines()[-1]
    table = json.loads((tmp_path / "table1.json").read_text())
    jsonschema.validate(table, TABLE1_SCHEMA)
    done = table["controllers"]["IBVS"]["episodes"]
    assert table["incomplete"] is True and len(done) >= 1
    assert len(done) + len(table["missing"]) == n
    assert "INCOMPLETE" in (tmp_path / "table1.md").read_text()


# ------------------------------------------------------------------ scenarios
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from crowrow_env.scenario import RANGES, Scenario, ScenarioError, load_scenario  # noqa: E402


def _file(tmp_path: Path, name: str, content: bytes | str | None) -> str:
    path = tmp_path / name
    if content is None:
        path.mkdir()
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return str(path)


@pytest.mark.parametrize("scenario, overrides, expect", [
    ("nominal", {"rates": {"control_hz": 0}}, r"nominal\.yaml.*'rates\.control_hz'.*\[1, 1000\]"),
    ("nominal", [1, 2], r"scenario_overrides must be a mapping.*list"),
    ("nominal", "v_d", r"scenario_overrides must be a mapping.*str"),
    (None, None, r"scenario must be a name .*NoneType"),
    (5, None, r"scenario must be a name .*int 5"),
    ("nominal", {"field": {"n_rows": 100001}}, r"'field\.n_rows'.*out of range.*\[1, 101\]"),
    ("nominal", {"field": {"row_spacing": 1e-9}}, r"'field\.row_spacing'.*\[0\.2, 5\] m"),
    ("nominal", {"field": {"followed": 2}}, r"'field\.followed'.*\['middle', 'left', 'right'\]"),
    ("nominal", {"field": {"row_length": 5000, "plant_spacing": 0.02}}, r"plants; allowed"),
])
def test_bad_scenario_values_name_the_file_key_and_range(scenario, overrides, expect) -> None:
    with pytest.raises(ScenarioError, match=expect):
        load_scenario(scenario, overrides)


@pytest.mark.parametrize("name, content, expect", [
    ("bin.yaml", b"\xff\xfe\x00\x81\x00binary", r"bin\.yaml: not a UTF-8 text file"),
    ("broken.yaml", "v_d: [1\n", r"broken\.yaml: malformed YAML at line 2"),
    ("x.yaml", None, r"x\.yaml: is a folder"),
    ("list.yaml", "- 1\n- 2\n", r"list\.yaml must hold a mapping"),
    ("huge.yaml", "duration: 1e9\n", r"huge\.yaml: scenario key 'duration'.*\[0\.01, 3600\] s"),
])
def test_bad_scenario_files_name_the_file(tmp_path: Path, name, content, expect) -> None:
    with pytest.raises(ScenarioError, match=expect):
        load_scenario(_file(tmp_path, name, content))


def test_an_exponent_without_a_dot_is_a_number(tmp_path: Path) -> None:
    sc = load_scenario(_file(tmp_path, "e.yaml", "duration: 1e3\nnoise: {rad: 5E-3}\n"))
    assert sc.duration == 1000.0 and sc.noise.rad == 0.005


def test_every_shipped_scenario_lies_in_the_ranges() -> None:
    from crowrow_env.scenario import available_scenarios

    for name in available_scenarios():
        assert isinstance(load_scenario(name), Scenario)


def test_evaluate_with_a_malformed_scenario_is_a_usage_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    broken = _file(tmp_path, "broken.yaml", "v_d: [1\n")
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--scenario", broken, "--out", str(tmp_path / "o"), *CHEAP])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "broken.yaml: malformed YAML" in err and "Traceback" not in err


_keys = st.sampled_from(sorted(RANGES) + ["name", "followed", "field.followed", "field.shape",
                                          "miscalibrate", "bogus", "field.bogus"])
_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**7, 10**7) | st.floats(allow_nan=True)
    | st.text(max_size=5) | st.sampled_from(["1e9", "middle", "arc", "camera"]),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner,
                                                              max_size=3),
    max_leaves=6)


def _nest(flat: dict[str, object]) -> dict[str, object]:
    out: dict[str, object] = {}
    for key, value in flat.items():
        head, _, tail = key.partition(".")
        if tail:
            sub = out.setdefault(head, {})
            if isinstance(sub, dict):
                sub[tail] = value
        else:
            out[head] = value
    return out


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(_keys, _values, max_size=5), st.booleans())
def test_any_scenario_mapping_loads_or_raises_scenario_error(flat, as_override) -> None:
    data = _nest(flat)
    try:
        sc = load_scenario("nominal", data) if as_override else load_scenario(data)
    except ScenarioError:
        return
    assert isinstance(sc, Scenario)


# ------------------------------------------------------------------ actions, seeds, obs

def test_docs_env_lists_every_scenario_range() -> None:
    text = (ROOT / "docs" / "env.md").read_text(encoding="utf-8")
    for key, (lo, hi, unit) in RANGES.items():
        assert f"| `{key}` | {lo:g} | {hi:g} | {unit} |" in text, key
