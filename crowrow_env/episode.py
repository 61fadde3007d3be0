"""The episode draw: everything random in an episode, from its seed, as a pure function.

:func:`draw_episode` turns a scenario and the episode's generator (the env's
``np_random``, seeded with the episode seed) into an :class:`Episode`: the field, the
actuator lag, the true and the believed camera, the start pose, and the streams of the
feature noise and of the appearance. Each random part (:data:`RANDOM_PARTS`) has its own
stream, drawn first from the generator, so a scenario variant that fixes one part (say
``lag: [0.3, 0.3]``) draws every other part exactly as the original: the same seed gives
every policy the same field, camera, lag, noise and start (paired comparisons).

:class:`SeedSchedule` maps reset seeds to episode seeds inside one seed block (a
``[lo, hi]`` range of the scenario's ``seeds``, or every seed without one) and walks the
block for seedless resets.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from crowrow_env.scenario import AppearanceRandomization, Scenario, Seeds
from crowrow_env.sim.field import Field, generate_field
from crowrow_env.sim.layout import generate_layout_field
from crowrow_env.vision.camera import CameraModel

#: The scenario's ``miscalibrate`` values: which camera is drawn miscalibrated.
MISCALIBRATE_MODES: tuple[str, ...] = typing.get_args(
    typing.get_type_hints(Scenario)["miscalibrate"])
#: The random parts of an episode, each drawn from its own stream, in this order.
RANDOM_PARTS = ("field", "lag", "camera", "start", "noise", "appearance")
#: The env's ``split`` values: None (no block) or a block of the scenario's ``seeds``.
SPLITS: tuple[str | None, ...] = (None, *(f.name for f in dataclasses.fields(Seeds)))
#: Seedless resets without a split draw episode seeds in [0, SEEDLESS_MAX].
SEEDLESS_MAX = 2**31 - 1
#: Ranges up to this many seeds are walked as random permutations by seedless resets.
PERMUTED_MAX = 1 << 22
_SEED_STREAM_TAG = 0x5EED  # keeps the episode-seed stream apart from np_random's


@dataclass(frozen=True)
class Episode:
    """One episode's draw (:func:`draw_episode`).

    Attributes:
        field: the generated field.
        lag: the actuator time constant lambda (s).
        camera: the true camera (features and images come from it).
        nominal_camera: the camera the controllers believe.
        start: the start pose (x m, y m, theta rad).
        noise: the feature-noise stream (the geometry feature source draws from it).
        appearance: the appearance stream (the renderer draws its colours from it).
    """

    field: Field
    lag: float
    camera: CameraModel
    nominal_camera: CameraModel
    start: tuple[float, float, float]
    noise: np.random.Generator
    appearance: np.random.Generator


def draw_episode(scenario: Scenario, rng: np.random.Generator,
                 base_camera: CameraModel | None = None) -> Episode:
    """The episode of ``scenario`` that ``rng`` (seeded with the episode seed) gives.

    ``base_camera``: the uncalibrated camera (default ``CameraModel()``); the scenario's
    ``miscalibrate`` picks whether the true camera (``"camera"``) or the belief
    (``"belief"``) is its miscalibrated draw. A scenario whose ``start.in_view`` finds no
    start with the row in view in 1000 draws raises ValueError."""
    streams = rng.integers(2**63, size=len(RANDOM_PARTS))
    r = dict(zip(RANDOM_PARTS, (np.random.default_rng(int(k)) for k in streams)))
    sc = scenario
    if sc.layout is None:
        field = generate_field(sc.field, r["field"])
    else:  # a whole field: headlands and gaps (crowrow_env.sim.layout)
        field = generate_layout_field(sc.field, sc.layout, r["field"])[0]
    lo, hi = sc.lag
    lag = float(r["lag"].uniform(lo, hi)) if hi > lo else float(lo)
    base = base_camera or CameraModel()
    drawn = base.miscalibrated(sc.miscalibration, r["camera"]) if sc.miscalibration > 0 \
        else base
    if sc.miscalibrate == "camera":  # the true camera is off, the belief nominal
        camera, nominal = drawn, base
    else:  # "belief": the true camera is nominal, the belief off
        camera, nominal = base, drawn
    start = draw_start(sc, field, camera, r["start"])
    return Episode(field, lag, camera, nominal, start, r["noise"], r["appearance"])


def draw_start(scenario: Scenario, field: Field, camera: CameraModel,
               rng: np.random.Generator) -> tuple[float, float, float]:
    """The start pose (``Scenario.start``): jitter, mirroring, and the in-view redraw
    (the extra draws only where ``both_sides`` / ``in_view`` ask for them)."""
    st = scenario.start
    for _ in range(1000):
        pose = (st.x, st.y + rng.uniform(-st.jitter_y, st.jitter_y),
                st.theta + rng.uniform(-st.jitter_theta, st.jitter_theta))
        if st.both_sides and rng.random() < 0.5:
            pose = (pose[0], -pose[1], -pose[2])
        if not st.in_view:
            return pose
        p, d = field.row_line(pose, t_x=camera.t_x)
        if camera.line_features(np.asarray(pose), p[:2], d[:2]).valid:
            return pose
    raise ValueError(f"scenario {scenario.name!r}: no start with the row in view "
                     "in 1000 draws of start (in_view: true)")


def draw_appearance(randomization: AppearanceRandomization,
                    rng: np.random.Generator) -> typing.Any:
    """The renderer's :class:`~crowrow_env.vision.render.Appearance` for the scenario's
    ``appearance`` record: the defaults, or with ``randomize`` their soil and plant
    colours scaled per channel by U[1 - soil / plant, 1 + ...], the brightness by
    U[1 - brightness, 1 + brightness], and a drawn soil texture seed (imports the
    renderer, so PyBullet)."""
    from crowrow_env.vision.render import Appearance

    app = Appearance()
    ar = randomization
    if ar.randomize:
        def jit(rgb: tuple[int, int, int], f: float) -> tuple[int, int, int]:
            k = rng.uniform(1 - f, 1 + f, 3)
            r, g, b = (int(np.clip(c * kk, 0, 255)) for c, kk in zip(rgb, k))
            return r, g, b

        app = dataclasses.replace(
            app, soil_rgb=jit(app.soil_rgb, ar.soil), plant_rgb=jit(app.plant_rgb, ar.plant),
            brightness=float(rng.uniform(1 - ar.brightness, 1 + ar.brightness)),
            texture_seed=int(rng.integers(1 << 30)))
    return app


class SeedSchedule:
    """Episode seeds inside one inclusive block ``[lo, hi]`` (None: [0, SEEDLESS_MAX]).

    A reset seed ``s`` is mapped to ``lo + s mod n`` (:meth:`episode_seed`: the
    identity on the block's own seeds, and on every seed without a block). A seedless
    reset takes :meth:`next_seed`: the next element of a random permutation of the block
    (a new permutation after all n were used, so no seed repeats within n episodes),
    or, for a block over :data:`PERMUTED_MAX` seeds, a uniform draw from it. That stream
    is seeded by the last seeded reset (:meth:`seeded`), apart from the episode's own
    generator; before any, from entropy, as gymnasium's."""

    def __init__(self, block: tuple[int, int] | None = None) -> None:
        self.block = block
        self.lo, self.hi = (0, SEEDLESS_MAX) if block is None else (int(block[0]),
                                                                    int(block[1]))
        self._stream: np.random.Generator | None = None
        self._order: NDArray[np.int64] | None = None
        self._next = 0

    def episode_seed(self, seed: int) -> int:
        """The episode seed of reset ``seed``."""
        if self.block is None:
            return int(seed)
        return self.lo + int(seed) % (self.hi - self.lo + 1)

    def seeded(self, seed: int) -> int:
        """A seeded reset: its episode seed, which also seeds the seedless stream."""
        ep = self.episode_seed(seed)
        self._stream = np.random.default_rng([ep, _SEED_STREAM_TAG])
        self._order = None
        return ep

    def next_seed(self) -> int:
        """The episode seed of a seedless reset (class docstring)."""
        if self._stream is None:
            self._stream = np.random.default_rng()
        n = self.hi - self.lo + 1
        if n > PERMUTED_MAX:
            return self.lo + int(self._stream.integers(n))
        if self._order is None or self._next >= n:
            self._order, self._next = self._stream.permutation(n).astype(np.int64), 0
        self._next += 1
        return self.lo + int(self._order[self._next - 1])
