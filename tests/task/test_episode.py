"""The episode draw (draw_episode) and the seed blocks (SeedSchedule), without PyBullet."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from crowrow_env.episode import (
    MISCALIBRATE_MODES,
    RANDOM_PARTS,
    SPLITS,
    Episode,
    SeedSchedule,
    draw_episode,
)
from crowrow_env.scenario import Seeds, load_scenario


def _draw(scenario: str, seed: int, overrides: dict | None = None) -> Episode:
    return draw_episode(load_scenario(scenario, overrides), np.random.default_rng(seed))


def _same_field(a: Episode, b: Episode) -> bool:
    pa, pb = a.field.plants, b.field.plants
    return (np.array_equal(pa.x, pb.x) and np.array_equal(pa.y, pb.y)
            and np.array_equal(pa.row, pb.row))


def test_same_seed_same_episode_for_every_policy() -> None:
    # paired comparison: whatever policy runs next, the seed fixes the field, the cameras,
    # the lag, the noise and the start
    a, b = _draw("paper", 1_000_000), _draw("paper", 1_000_000)
    assert _same_field(a, b)
    assert a.camera == b.camera and a.nominal_camera == b.nominal_camera
    assert a.lag == b.lag and a.start == b.start
    np.testing.assert_array_equal(a.noise.normal(size=50), b.noise.normal(size=50))
    np.testing.assert_array_equal(a.appearance.random(5), b.appearance.random(5))
    c = _draw("paper", 1_000_001)
    assert not _same_field(a, c) and c.lag != a.lag and c.start != a.start
    assert c.nominal_camera != a.nominal_camera


def test_draw_is_paper_like() -> None:
    sc = load_scenario("paper")
    ep = _draw("paper", 1_000_003)
    lo, hi = sc.lag
    assert lo <= ep.lag <= hi and lo < hi
    assert ep.camera == ep.nominal_camera.__class__()  # belief mode: the true camera is nominal
    assert ep.nominal_camera != ep.camera
    assert ep.start[1] == pytest.approx(sc.start.y, abs=sc.start.jitter_y + 1e-12)


def test_fixing_one_part_leaves_the_others_draws() -> None:
    # each random part has its own stream: fixing the lag changes nothing else
    a = _draw("paper", 1_000_002)
    b = _draw("paper", 1_000_002, {"lag": [0.3, 0.3]})
    assert b.lag == 0.3 != a.lag
    assert _same_field(a, b) and a.start == b.start and a.nominal_camera == b.nominal_camera
    np.testing.assert_array_equal(a.noise.normal(size=20), b.noise.normal(size=20))


def test_miscalibrate_modes_swap_the_cameras_with_the_same_factors() -> None:
    assert MISCALIBRATE_MODES == ("belief", "camera")
    belief = _draw("paper", 5, {"miscalibrate": "belief"})
    camera = _draw("paper", 5, {"miscalibrate": "camera"})
    assert belief.nominal_camera == camera.camera and belief.camera == camera.nominal_camera


def test_the_draw_needs_no_pybullet() -> None:
    code = ("import sys, numpy as np\n"
            "from crowrow_env.episode import draw_episode\n"
            "from crowrow_env.scenario import load_scenario\n"
            "draw_episode(load_scenario('paper'), np.random.default_rng(0))\n"
            "print('pybullet' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_random_parts_are_the_documented_ones() -> None:
    assert RANDOM_PARTS == ("field", "lag", "camera", "start", "noise", "appearance")


# ------------------------------------------------------------------ seed blocks
def test_splits_are_the_seed_blocks_of_the_record() -> None:
    import dataclasses

    assert SPLITS == (None, *(f.name for f in dataclasses.fields(Seeds)))
    assert "train" in SPLITS and "test" in SPLITS


@pytest.mark.parametrize("block", [(0, 99), (1_000_000, 1_000_009), (7, 7)])
def test_schedule_maps_into_its_block_and_walks_it_without_repeats(block: tuple) -> None:
    lo, hi = block
    n = hi - lo + 1
    s = SeedSchedule(block)
    assert s.episode_seed(lo) == lo and s.episode_seed(hi) == hi  # its own seeds: identity
    assert all(lo <= s.episode_seed(k) <= hi for k in range(0, 10**6, 9973))
    assert s.seeded(3) == lo + 3 % n
    walk = [s.next_seed() for _ in range(n)]
    assert sorted(walk) == list(range(lo, hi + 1))  # a permutation: no repeat within n
    again = SeedSchedule(block)
    again.seeded(3)
    assert [again.next_seed() for _ in range(n)] == walk  # seeded by the last seeded reset


def test_schedule_without_a_block_is_the_identity() -> None:
    s = SeedSchedule(None)
    assert s.episode_seed(123_456_789) == 123_456_789 == s.seeded(123_456_789)
    assert all(0 <= s.next_seed() <= 2**31 - 1 for _ in range(5))
