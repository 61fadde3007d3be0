"""Long runs meet the outside world: stop signals, a dead parent, a dead worker, policies
that exit, hang or never finish importing, a full disk, file modes, Ctrl-C during
training, and ``--resume`` (docs/reliability.md, "Long runs").

Signals go only to processes these tests started (their pids, never a group or a name).
The test policies are named by spec (``tests.reliability_policies:NAME``, a module that
imports nothing heavy, so that a worker imports it well within a bound); the subprocess
tests put the repository on ``PYTHONPATH`` so that spawned workers find it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import pytest
import yaml

from crowrow_env.study import pool
from crowrow_env.study.cli import build_parser, main
from crowrow_env.study.journal import journal_path
from crowrow_env.study.reproduce import TABLE1_SCHEMA, run_study
from crowrow_env.study.runner import EpisodeJob, LocalBackend, run_jobs
from tests.reliability_policies import HANG_ENV

ROOT = Path(__file__).resolve().parents[2]
LINUX = sys.platform.startswith("linux")
#: The cheapest real episodes: exact geometry, the lagged unicycle, 1 s.
CHEAP = ["--duration", "1", "--feature-source", "geometry", "--dynamics", "kinematic",
         "--no-progress"]
CHEAP_KW = {"scenario": "nominal", "scenario_overrides": {"duration": 0.5},
            "dynamics": "kinematic", "feature_source": "geometry"}
ME = "tests.reliability_policies"


# ------------------------------------------------------------------ helpers
def _descendants(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (Linux /proc)."""
    found: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = (task / "children").read_text().split()
            except OSError:
                continue
            for k in map(int, kids):
                if k not in found:
                    found.add(k)
                    todo.append(k)
    return found


def _alive(pids: set[int]) -> set[int]:
    out = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":  # a zombie has exited
            out.add(p)
    return out


def _journal_results(path: Path) -> int:
    if not path.exists():
        return 0
    n = 0
    for line in path.read_text().splitlines()[1:]:
        try:
            n += json.loads(line).get("result") is not None
        except ValueError:
            pass
    return n


def _start(argv: list[str], hang: bool) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop(HANG_ENV, None)
    if hang:
        env[HANG_ENV] = "1"
    return subprocess.Popen([sys.executable, "-m", "crowrow_env", *argv], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for(proc: subprocess.Popen, journal: Path, n: int, limit: float = 240) -> None:
    """Until ``journal`` holds ``n`` episodes with a result (the process still running)."""
    t0 = time.monotonic()
    while _journal_results(journal) < n:
        if proc.poll() is not None:
            raise AssertionError(proc.stderr.read().decode(errors="replace"))
        assert time.monotonic() - t0 < limit, "no episode finished"
        time.sleep(0.1)


def _gone_within(pids: set[int], seconds: float) -> set[int]:
    t0 = time.monotonic()
    while _alive(pids) and time.monotonic() - t0 < seconds:
        time.sleep(0.1)
    return _alive(pids)


#: The keys that hold measured times (wall and CPU seconds), which a rerun changes.
TIMINGS = {"elapsed_s", "episode_cpu_s", "cpu_s", "wall_s"}


def _no_timings(table: object) -> object:
    """``table`` without its measured times, at any depth."""
    if isinstance(table, dict):
        return {k: _no_timings(v) for k, v in table.items() if k not in TIMINGS}
    if isinstance(table, list):
        return [_no_timings(v) for v in table]
    return table


# ------------------------------------------------------------------ 1. SIGTERM
@pytest.mark.skipif(not LINUX, reason="reads /proc")
def test_sigterm_stops_the_workers_and_writes_an_incomplete_table(tmp_path: Path) -> None:
    """SIGTERM to the parent of a --workers 2 run once two episodes have finished (the
    other two hang): a table of the finished episodes marked incomplete, exit 143, one
    line, and the workers and the resource tracker stopped."""
    out = tmp_path / "out"
    proc = _start(["reproduce", "baselines:IBVS", f"{ME}:hangs_if_told", "--seeds", "2",
                   "--workers", "2", "--out", str(out), *CHEAP], hang=True)
    try:
        _wait_for(proc, journal_path(out, "reproduce"), 2)
        time.sleep(0.5)  # both workers inside the hanging episodes
        kids = _descendants(proc.pid)
        assert len(kids) >= 2, kids
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = err.decode(errors="replace")
    assert proc.returncode == 128 + signal.SIGTERM, text
    assert "Traceback" not in text, text
    assert "interrupted: 2 of 4 episode(s) finished" in text.strip().splitlines()[-1]
    assert not _gone_within(kids, 10), "processes left running after SIGTERM"
    table = json.loads((out / "table1.json").read_text())
    jsonschema.validate(table, TABLE1_SCHEMA)
    assert table["incomplete"] is True
    assert len(table["controllers"]["IBVS"]["episodes"]) == 2
    assert {(m["spec"], m["seed"]) for m in table["missing"]} == {
        (f"{ME}:hangs_if_told", s) for s in table["seeds"]}


# ------------------------------------------------------------------ 2. SIGKILL, resume
@pytest.mark.skipif(not LINUX, reason="reads /proc")
def test_sigkill_of_the_parent_stops_the_workers_and_resume_gives_the_same_table(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """SIGKILL of the parent of a --workers 2 run: its workers (and the resource tracker)
    exit. ``--resume`` then runs only the episodes the journal lacks and writes the same
    table1.json (all but the wall time) and figures as an uninterrupted run."""
    out, fresh = tmp_path / "out", tmp_path / "fresh"
    argv = ["reproduce", "baselines:IBVS", f"{ME}:hangs_if_told", "--seeds", "2", *CHEAP]
    journal = journal_path(out, "reproduce")
    proc = _start([*argv, "--workers", "2", "--out", str(out)], hang=True)
    try:
        _wait_for(proc, journal, 2)
        time.sleep(0.5)
        kids = _descendants(proc.pid)
        assert len(kids) >= 2, kids
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert not _gone_within(kids, 10), "workers outlived their SIGKILLed parent"
    assert not (out / "table1.json").exists()

    monkeypatch.delenv(HANG_ENV, raising=False)
    assert main([*argv, "--workers", "1", "--out", str(out), "--resume"]) == 0
    lines = journal.read_text().splitlines()
    assert len(lines) == 1 + 2 + 2  # header, the 2 journalled, the 2 run on resume
    assert main([*argv, "--workers", "1", "--out", str(fresh)]) == 0
    resumed = json.loads((out / "table1.json").read_text())
    assert _no_timings(resumed) == _no_timings(json.loads((fresh / "table1.json").read_text()))
    assert resumed["incomplete"] is False and not resumed["errors"]
    for fig in ("fig6.png", "fig7.png", "fig8.png"):  # the traces come back exactly
        assert (out / fig).read_bytes() == (fresh / fig).read_bytes(), fig


def test_resume_refuses_a_journal_of_another_config(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["evaluate", "baselines:IBVS", *CHEAP, "--workers", "1", "--out", str(tmp_path)]
    assert main([*argv, "--seeds", "1"]) == 0
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--seeds", "2", "--resume"])
    assert exc.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "--seeds is 1 there, 2 here" in line and "evaluate.journal.jsonl" in line
    # a line broken in the middle of the journal (not the last one, cut by a kill)
    path = journal_path(tmp_path, "evaluate")
    path.write_text(path.read_text() + "{not json\n" + "{}\n")
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--seeds", "1", "--resume"])
    assert exc.value.code == 2 and "line 3 is not a journal entry" in capsys.readouterr().err


def test_a_last_line_cut_short_is_dropped_and_rerun(tmp_path: Path) -> None:
    argv = ["evaluate", "baselines:IBVS", *CHEAP, "--workers", "1", "--seeds", "2",
            "--out", str(tmp_path)]
    assert main(argv) == 0
    path = journal_path(tmp_path, "evaluate")
    full = json.loads((tmp_path / "table1.json").read_text())
    head, first, second = path.read_text().splitlines()
    path.write_text(f"{head}\n{first}\n{second[: len(second) // 2]}")  # killed mid-write
    assert main([*argv, "--resume"]) == 0
    assert len(path.read_text().splitlines()) == 3
    assert _no_timings(json.loads((tmp_path / "table1.json").read_text())) == \
        _no_timings(full)


def _tiny_leaderboard(tmp_path: Path) -> Path:
    cfg = {"seeds": 2, "miscalibrate": "belief",
           "tracks": {"features": {"env": {"feature_source": "geometry",
                                           "dynamics": "kinematic"},
                                   "scenarios": ["nominal"],
                                   "policies": ["baselines:IBVS", "baselines:UVC"]}},
           "quick": {"seeds": 2, "duration": 1.0}}
    path = tmp_path / "lb.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_a_resumed_leaderboard_writes_the_same_table(tmp_path: Path) -> None:
    """A leaderboard resumed from a journal that lacks two of its four episodes gives
    the same leaderboard.json as the uninterrupted run, apart from the wall time."""
    cfg = _tiny_leaderboard(tmp_path)
    argv = ["leaderboard", "--config", str(cfg), "--quick", "--workers", "1",
            "--no-progress", "--out", str(tmp_path / "lb")]
    assert main(argv) == 0
    full = json.loads((tmp_path / "lb" / "leaderboard.json").read_text())
    path = journal_path(tmp_path / "lb", "leaderboard")
    lines = path.read_text().splitlines()
    assert len(lines) == 5
    path.write_text("\n".join(lines[:1] + lines[2:4]) + "\n")
    assert main([*argv, "--resume"]) == 0
    again = json.loads((tmp_path / "lb" / "leaderboard.json").read_text())
    assert (full.pop("resumed_episodes"), again.pop("resumed_episodes")) == (0, 2)
    assert _no_timings(again) == _no_timings(full)
    assert len(path.read_text().splitlines()) == 5
    md = (tmp_path / "lb" / "leaderboard.md").read_text()
    assert "4 episodes (2 of them read back by `--resume`" in md


# ------------------------------------------------------------------ 3. a dead worker
def test_a_killed_worker_is_an_error_the_pool_is_rebuilt_and_the_others_kept(
        tmp_path: Path) -> None:
    """Two workers: one is SIGKILLed while the other runs ``slow_uvc`` (3 s): the dead
    worker's episode is ``WorkerDied``, ``slow_uvc``'s is run again on the rebuilt pool,
    and the queued IBVS episode runs there too."""
    table = run_study((f"{ME}:kills_its_worker", f"{ME}:slow_uvc", "baselines:IBVS"),
                      scenario="nominal", n_seeds=1, duration=0.5, feature_source="geometry",
                      dynamics="kinematic", out=tmp_path, progress=False,
                      backend=LocalBackend(2))
    (err,) = table["errors"]
    assert err["spec"] == f"{ME}:kills_its_worker"
    assert err["error"].startswith("WorkerDied")
    # the signal is named when the pool knew the episode's worker; a worker killed before
    # the pool recorded it (a race at the episode's start) gives the general message
    assert ("killed by SIGKILL" in err["error"]
            or "before this episode's worker was known" in err["error"]), err["error"]
    for name in ("slow_uvc", "IBVS"):
        assert [e["seed"] for e in table["controllers"][name]["episodes"]] == table["seeds"]
    assert (tmp_path / "table1.json").is_file()


# ------------------------------------------------------------------ 4. SystemExit
@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_policy_raising_systemexit_or_keyboardinterrupt_is_an_episode_error(
        workers: str, tmp_path: Path) -> None:
    rc = main(["evaluate", f"{ME}:exits", f"{ME}:interrupts", "baselines:IBVS", *CHEAP,
               "--seeds", "1", "--workers", workers, "--out", str(tmp_path)])
    assert rc == 1
    table = json.loads((tmp_path / "table1.json").read_text())
    errors = {e["spec"]: e["error"].splitlines()[0] for e in table["errors"]}
    assert errors == {f"{ME}:exits": "SystemExit: 3", f"{ME}:interrupts": "KeyboardInterrupt: "}
    assert len(table["controllers"]["IBVS"]["episodes"]) == 1


# ------------------------------------------------------------------ 5. --episode-timeout
@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_hung_predict_times_out_and_the_run_goes_on(workers: str, tmp_path: Path) -> None:
    rc = main(["evaluate", f"{ME}:sleeps_in_predict", "baselines:IBVS", *CHEAP,
               "--seeds", "1", "--workers", workers, "--episode-timeout", "3",
               "--out", str(tmp_path)])
    assert rc == 1
    table = json.loads((tmp_path / "table1.json").read_text())
    (err,) = table["errors"]
    assert err["error"].startswith(f"EpisodeTimeout: episode {ME}:sleeps_in_predict seed")
    assert "did not return within 3 s" in err["error"]
    assert len(table["controllers"]["IBVS"]["episodes"]) == 1


def test_a_worker_deaf_to_the_alarm_is_killed_past_the_bound(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pool, "KILL_GRACE_S", 1.0)
    jobs = [EpisodeJob(f"{ME}:sleeps_deaf_to_alarms", CHEAP_KW, 1_000_000),
            EpisodeJob("baselines:IBVS", CHEAP_KW, 1_000_000),
            EpisodeJob("baselines:IBVS", CHEAP_KW, 1_000_001)]
    deaf, *others = run_jobs(jobs, backend=LocalBackend(2, episode_timeout=3.0),
                             progress=False, on_error=lambda o: None)
    assert deaf.error.startswith("EpisodeTimeout") and "worker was killed" in deaf.error
    assert all(o.ok for o in others)


@pytest.mark.parametrize("command", ["evaluate", "leaderboard"])
def test_a_module_whose_import_never_returns_is_a_usage_error(
        command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = "tests.hang_on_import:policy"
    if command == "leaderboard":
        cfg = yaml.safe_load(_tiny_leaderboard(tmp_path).read_text())
        cfg["tracks"]["features"]["policies"].append(spec)
        (tmp_path / "lb.yaml").write_text(yaml.safe_dump(cfg))
        argv = ["leaderboard", "--config", str(tmp_path / "lb.yaml"), "--quick"]
    else:
        argv = ["evaluate", "baselines:IBVS", spec, *CHEAP]
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--episode-timeout", "1", "--no-progress", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "the import of 'tests.hang_on_import' did not return within 1 s" in line
    assert "tests.hang_on_import" not in sys.modules


def test_the_leaderboard_has_a_default_bound_and_the_others_none() -> None:
    parser = build_parser()
    assert parser.parse_args(["leaderboard"]).episode_timeout == 600.0
    for command in ("reproduce", "evaluate", "sweep"):
        assert parser.parse_args([command]).episode_timeout is None
    with pytest.raises(SystemExit):
        parser.parse_args(["evaluate", "--episode-timeout", "0"])


# ------------------------------------------------------------------ 6. a full disk
def test_docs_reliability_names_existing_tests() -> None:
    """Every test named in docs/reliability.md's long-runs table exists: ``name`` in
    this file or in test_reliability_outputs.py, ``tests/PATH.py::name`` in that file,
    ``::name`` in the cell's last file."""
    import re

    text = (ROOT / "docs" / "reliability.md").read_text(encoding="utf-8")
    section = text.split("## Long runs", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in section.splitlines() if ln.startswith("| ")][1:]
    assert len(rows) >= 9
    checked = 0
    for row in rows:
        cell = row.rstrip(" |").rsplit(" | ", 1)[-1]
        last = None
        for path, sep, name in re.findall(r"`(tests/[\w/]+\.py)?(::)?(test_\w+)`", cell):
            last = path or (last if sep else None)
            sources = [ROOT / last] if last else [
                ROOT / "tests/study/test_reliability.py",
                ROOT / "tests/study/test_reliability_outputs.py"]
            assert all(s.is_file() for s in sources), (row[:40], sources)
            assert any(f"def {name}(" in s.read_text(encoding="utf-8") for s in sources), (
                sources, name)
            checked += 1
    assert checked >= len(rows)
