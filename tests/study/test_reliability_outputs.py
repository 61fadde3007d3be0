"""Long runs meet the outside world, continued: a full disk keeps the previous result set,
result files get the umask's mode, the journal backend, and Ctrl-C during training
(docs/reliability.md)."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from crowrow_env.study.cli import main
from crowrow_env.study.journal import Journal, JournalBackend
from crowrow_env.study.outputs import atomic_savefig, atomic_write_text
from crowrow_env.study.runner import EpisodeJob, LocalBackend, run_jobs
from tests.study.test_reliability import CHEAP, CHEAP_KW, LINUX, _start


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())
            if p.is_file() and not p.name.endswith(".jsonl")}


def test_a_write_failing_mid_set_keeps_the_previous_set(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """ENOSPC on fig8.png, after table1.* and fig6-7 were written: one line, exit 1, and
    the folder holds the previous run's files, byte for byte, and nothing else."""
    from crowrow_env.study import figures

    argv = ["evaluate", "baselines:IBVS", *CHEAP, "--workers", "1", "--out", str(tmp_path)]
    assert main([*argv, "--seeds", "1"]) == 0
    before = _snapshot(tmp_path)
    assert set(before) == {"table1.md", "table1.json", "fig6.png", "fig7.png", "fig8.png"}
    capsys.readouterr()

    def full_disk(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(figures, "fig8", full_disk)
    assert main([*argv, "--seeds", "2"]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "No space left on device" in line and str(tmp_path) in line
    assert _snapshot(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [*before, "evaluate.journal.jsonl"])


def _mount_tmpfs(where: Path, size: str) -> bool:
    if os.geteuid() != 0 or not LINUX:
        return False
    where.mkdir()
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                          capture_output=True).returncode == 0


def test_a_full_disk_keeps_the_previous_set(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """A real ENOSPC: a 1 MB tmpfs filled to 16 KB free after a first run."""
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "1m"):
        pytest.skip("needs root to mount a small tmpfs")
    try:
        out = disk / "out"
        argv = ["evaluate", "baselines:IBVS", *CHEAP, "--workers", "1", "--out", str(out)]
        assert main([*argv, "--seeds", "1"]) == 0
        before = _snapshot(out)
        free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
        (disk / "filler").write_bytes(b"\0" * max(0, free - 16 * 1024))
        capsys.readouterr()
        assert main([*argv, "--seeds", "2"]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert "No space left on device" in err[-1] and "Traceback" not in "".join(err)
        assert _snapshot(out) == before
        assert not [p for p in out.iterdir() if p.name.startswith(".")]
    finally:
        subprocess.run(["umount", str(disk)], check=False)


# ------------------------------------------------------------------ 9. file modes
@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600)])
def test_result_files_get_the_umask_mode(umask: int, mode: int, tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    old = os.umask(umask)
    try:
        fig = plt.figure()
        atomic_savefig(fig, tmp_path / "f.png", dpi=20)
        plt.close(fig)
        atomic_write_text(tmp_path / "t.md", "x")
        assert main(["evaluate", "baselines:IBVS", *CHEAP, "--seeds", "1", "--workers", "1",
                     "--out", str(tmp_path / "ev")]) == 0
    finally:
        os.umask(old)
    files = [tmp_path / "f.png", tmp_path / "t.md", *(tmp_path / "ev").iterdir()]
    assert len(files) == 8
    assert {p.name: oct(p.stat().st_mode & 0o777) for p in files} == {
        p.name: oct(mode) for p in files}


# ------------------------------------------------------------------ the journal itself
def test_journal_backend_yields_the_journalled_and_records_the_rest(tmp_path: Path) -> None:
    jobs = [EpisodeJob("baselines:IBVS", CHEAP_KW, 1_000_000 + k, keep_trace=k == 0)
            for k in range(3)]
    path = tmp_path / "j.jsonl"
    first = run_jobs(jobs[:2], progress=False,
                     backend=JournalBackend(LocalBackend(1), Journal(path, "t", {"a": 1})))
    ran: list[EpisodeJob] = []

    def counting(job: EpisodeJob) -> object:
        ran.append(job)
        from crowrow_env.study.runner import run_job

        return run_job(job)

    class Counting(LocalBackend):
        def imap_unordered(self, fn, items):  # noqa: ANN001, ANN202
            return super().imap_unordered(counting, items)

    again = run_jobs(jobs, progress=False, backend=JournalBackend(
        Counting(1), Journal(path, "t", {"a": 1}, resume=True)))
    assert ran == jobs[2:]
    for a, b in zip(first, again[:2]):
        assert a.result.metrics == b.result.metrics and a.cpu_s == b.cpu_s
        assert a.result.trace.keys() == b.result.trace.keys()
        for key, arr in a.result.trace.items():
            assert arr.dtype == b.result.trace[key].dtype
            assert (arr.tobytes() == b.result.trace[key].tobytes()), key
    assert again[0].result.trace and not again[1].result.trace


# ------------------------------------------------------------------ 12. Ctrl-C in training
@pytest.mark.skipif(not LINUX, reason="reads /proc")
def test_ctrl_c_during_training_saves_final_zip_and_names_the_last_checkpoint(
        tmp_path: Path) -> None:
    from agents.config import CONFIG_DIR, load_config

    raw = load_config(CONFIG_DIR / "ppo_features.yaml").raw  # its extends: resolved
    raw.update(name="tiny", n_envs=2, vec_env="dummy", checkpoint={"freq": 64},
               eval={"freq": 10**6, "n_episodes": 1})
    raw["env_kwargs"]["dynamics"] = "kinematic"
    raw["hyperparams"].update(n_steps=32, batch_size=32, n_epochs=1)
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    run = tmp_path / "run"
    proc = _start(["train", str(cfg), "--n-timesteps", "1000000", "--out", str(run),
                   "--no-progress"], hang=False)
    try:
        t0 = time.monotonic()
        while not list((run / "checkpoints").glob("*_steps.json")):
            assert proc.poll() is None, proc.stderr.read().decode(errors="replace")
            assert time.monotonic() - t0 < 240, "no checkpoint written"
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = err.decode(errors="replace")
    assert proc.returncode == 130, text
    assert "Traceback" not in text, text
    ckpts = sorted((run / "checkpoints").glob("*_steps.json"),
                   key=lambda p: int(p.stem.rsplit("_", 2)[-2]))
    line = text.strip().splitlines()[-1]
    assert f"the last checkpoint written is {ckpts[-1].with_suffix('.zip')}" in line, line
    assert f"{run / 'final.zip'} saved from the current model" in line
    meta = json.loads((run / "final.json").read_text())
    assert meta["interrupted"] is True
    assert meta["timesteps"] >= json.loads(ckpts[-1].read_text())["timesteps"]
    from stable_baselines3 import PPO

    assert PPO.load(run / "final.zip", device="cpu").num_timesteps == meta["timesteps"]


# ------------------------------------------------------------------ the docs
