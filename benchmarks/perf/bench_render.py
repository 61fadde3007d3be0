"""Render + perception frames/s on ONE core, before (a git revision) and after (the
working tree), measured in the same process, and where the time goes.

    taskset -c 0 .venv/bin/python benchmarks/perf/bench_render.py --baseline 5296613 --frames 200

A camera drives along the nominal scenario's test field at 1.5 m/s seen at 30 Hz
(0.05 m per frame), weaving +-0.1 m and +-0.1 rad: the env's frame sequence. For each
size, each variant renders the same poses (``render``), detects on its own frames
(``perception``) and does both (``render+perception``); old and new alternate over
``--repeats`` rounds and the median frames/s of the rounds is printed (wall clock,
cv2.setNumThreads(1)), then the same from thread CPU time (what one idle core would give
on a machine shared with other work). ``render+tracked`` is render and
:class:`~crowrow_env.vision.tracking.RowTracker` (odometry from the pose steps, Kalman
filter, detection in the predicted RoI), working tree only. The stage table splits the
working tree's render+perception time (thread CPU time) into chunk culling,
TinyRenderer, ground composite, the rest of render, segmentation and the rest of the
detector.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
import crowrow_env.vision.perception as new_perception  # noqa: E402
import crowrow_env.vision.render as new_render  # noqa: E402
from crowrow_env.scenario import load_scenario  # noqa: E402
from crowrow_env.sim.field import generate_field  # noqa: E402
from crowrow_env.vision.camera import CameraModel  # noqa: E402
from crowrow_env.vision.tracking import RowTracker  # noqa: E402

MINE = ("render", "perception", "segmentation")


def load_revision(rev: str) -> dict[str, ModuleType]:
    """render/perception/segmentation of git revision ``rev`` as a private package."""
    pkg = "crowrow_baseline"
    tmp = Path(tempfile.mkdtemp()) / pkg
    tmp.mkdir()
    (tmp / "__init__.py").write_text("")
    mods = {}
    for name in ("segmentation", "render", "perception"):  # dependency order
        src = _show(rev, name)
        for m in MINE:
            src = src.replace(f"crowrow_env.{m} ", f"{pkg}.{m} ").replace(
                f"crowrow_env.{m}\n", f"{pkg}.{m}\n")
        path = tmp / f"{name}.py"
        path.write_text(src)
        spec = importlib.util.spec_from_file_location(f"{pkg}.{name}", path)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[f"{pkg}.{name}"] = mod
        spec.loader.exec_module(mod)
        mods[name] = mod
    return mods


def _show(rev: str, name: str) -> str:
    """The source of module ``name`` at ``rev`` (``crowrow_env/vision/`` or, before the
    package's layers, ``crowrow_env/``)."""
    for path in (f"crowrow_env/vision/{name}.py", f"crowrow_env/{name}.py"):
        proc = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT,
                              capture_output=True, text=True)
        if proc.returncode == 0:
            return proc.stdout.replace(f"crowrow_env.vision.{name}", f"crowrow_env.{name}")
    raise SystemExit(f"{rev} has no {name}.py")


def poses(field: Any, n: int) -> list[tuple[float, float, float]]:
    y0 = float(field.row_line((0.0, 0.0, 0.0))[0][1])
    return [(2.0 + 0.05 * i, y0 + 0.1 * np.sin(i / 20), 0.1 * np.cos(i / 15)) for i in range(n)]


def _fps(fn: Any, n: int) -> tuple[float, float]:
    """(wall-clock, thread-CPU) frames/s of ``fn`` over ``n`` frames."""
    t0, c0 = time.perf_counter(), time.thread_time()
    fn()
    return n / (time.perf_counter() - t0), n / (time.thread_time() - c0)


def measure(render_mod: ModuleType, perc_mod: ModuleType, field: Any, cam: CameraModel,
            qs: list, plant_height: float, render_scale: float | None = None
            ) -> dict[str, Any]:
    """frames/s closures of one variant (warmed up); ``render_scale`` None is the
    variant's default."""
    kw = {} if render_scale is None else {"render_scale": render_scale}
    r = render_mod.Renderer(field, cam, **kw)
    det = perc_mod.RowDetector(camera=cam, plant_height=plant_height)
    frames = [r.render_pose(q) for q in qs]  # also builds every chunk mesh once

    def render() -> None:
        for q in qs:
            r.render_pose(q)

    def perceive() -> None:
        det.reset()
        for img in frames:
            det.detect(img)

    def both() -> None:
        det.reset()
        for q in qs:
            det.detect(r.render_pose(q))

    out = {"render": render, "perception": perceive, "render+perception": both,
           "renderer": r, "detector": det}
    if perc_mod is new_perception:  # the tracker exists in the working tree only
        tracker = RowTracker(detector=perc_mod.RowDetector(camera=cam,
                                                           plant_height=plant_height))
        moves = odometry(qs)

        def tracked() -> None:
            tracker.reset()
            for q, (v, w) in zip(qs, moves):
                tracker.odometry(v, w, FRAME_DT)
                tracker.track(r.render_pose(q))

        out["render+tracked"] = tracked
    return out


#: Camera frame period (s): 30 Hz.
FRAME_DT = 1.0 / 30.0


def odometry(qs: list[tuple[float, float, float]]) -> list[tuple[float, float]]:
    """(v [m/s], omega [rad/s]) that move each pose of ``qs`` to the next in one frame
    period (the first: no motion), for :meth:`RowTracker.odometry`."""
    out = [(0.0, 0.0)]
    for a, b in zip(qs, qs[1:]):
        out.append((float(np.hypot(b[0] - a[0], b[1] - a[1])) / FRAME_DT,
                    (b[2] - a[2]) / FRAME_DT))
    return out


def stages(v: dict[str, Any], qs: list) -> dict[str, float]:
    """Per-frame thread CPU ms of the working tree's stages (monkey-patched timers)."""
    r, det = v["renderer"], v["detector"]
    acc: dict[str, float] = {}

    def timed(name: str, fn: Any) -> Any:
        def wrap(*a: Any, **k: Any) -> Any:
            t0 = time.thread_time()
            out = fn(*a, **k)
            acc[name] = acc.get(name, 0.0) + time.thread_time() - t0
            return out
        return wrap

    orig_gci = new_render.p.getCameraImage
    new_render.p.getCameraImage = timed("TinyRenderer", orig_gci)
    r._update_chunks = timed("culling", r._update_chunks)
    r._ground = timed("ground", r._ground)
    det.segmenter = _TimedSegmenter(det.segmenter, acc)
    try:
        det.reset()
        t0 = time.thread_time()
        for q in qs:
            img = timed("render", r.render_pose)(q)
            timed("perception", det.detect)(img)
        total = time.thread_time() - t0
    finally:
        new_render.p.getCameraImage = orig_gci
        del r._update_chunks, r._ground
    n = len(qs)
    out = {k: 1e3 * acc.get(k, 0.0) / n for k in ("culling", "TinyRenderer", "ground")}
    out["render other"] = 1e3 * acc["render"] / n - sum(out.values())
    out["segmentation"] = 1e3 * acc["segment"] / n
    out["detector other"] = 1e3 * acc["perception"] / n - out["segmentation"]
    out["total"] = 1e3 * total / n
    return out


class _TimedSegmenter:
    def __init__(self, seg: Any, acc: dict[str, float]) -> None:
        self._seg, self._acc = seg, acc

    def segment(self, img: np.ndarray) -> np.ndarray:
        t0 = time.thread_time()
        out = self._seg.segment(img)
        self._acc["segment"] = self._acc.get("segment", 0.0) + time.thread_time() - t0
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default=None, help="git revision to compare against")
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sizes", default="640x480,160x120")
    ap.add_argument("--render-scale", type=float, default=None,
                    help="Renderer render_scale for every variant (default: each one's own)")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    sc = load_scenario("nominal")
    field = generate_field(sc.field, np.random.default_rng(sc.seeds.dev[0]))
    qs = poses(field, args.frames)
    variants = {"new": (new_render, new_perception)}
    if args.baseline:
        old = load_revision(args.baseline)
        variants = {f"{args.baseline}": (old["render"], old["perception"]), **variants}
    h = 0.5 * sc.field.plant_height
    print(f"one core, cv2 threads 1, {args.frames} frames x {args.repeats} rounds, median "
          "frames/s (wall)\n")
    head = ("| size | variant | render | perception | render+perception | render+tracked |\n"
            "|---|---|---|---|---|---|")
    print(head)
    stage_rows, cpu_rows = [], []
    for size in args.sizes.split(","):
        W, H = (int(v) for v in size.split("x"))
        cam = CameraModel().with_resolution(W, H)
        vs = {k: measure(rm, pm, field, cam, qs, h, args.render_scale)
              for k, (rm, pm) in variants.items()}
        res: dict[str, dict[str, list[float]]] = {k: {} for k in vs}
        for _ in range(args.repeats):
            for key in ("render", "perception", "render+perception", "render+tracked"):
                for k, v in vs.items():
                    if key in v:
                        res[k].setdefault(key, []).append(_fps(v[key], len(qs)))
        for k in vs:
            for which, rows in ((0, None), (1, cpu_rows)):
                med = {key: statistics.median(x[which] for x in xs)
                       for key, xs in res[k].items()}
                tracked = f"{med['render+tracked']:.1f}" if "render+tracked" in med else "-"
                line = (f"| {W}x{H} | {k} | {med['render']:.1f} | {med['perception']:.1f} "
                        f"| {med['render+perception']:.1f} | {tracked} |")
                print(line) if rows is None else rows.append(line)
        stage_rows.append((size, stages(vs["new"], qs)))
        for v in vs.values():
            v["renderer"].close()
    print("\nthe same, frames/s of thread CPU time:\n")
    print(head)
    print("\n".join(cpu_rows))
    print("\nworking tree, per-frame thread CPU ms by stage:\n")
    keys = list(stage_rows[0][1])
    print("| size | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for size, st in stage_rows:
        print(f"| {size} | " + " | ".join(f"{st[k]:.2f}" for k in keys) + " |")


if __name__ == "__main__":
    main()
