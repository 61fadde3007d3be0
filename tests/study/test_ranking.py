"""Honest ranks: the order by point estimates, and shared ranks where the paired
intervals of the neighbours' differences include 0."""

from __future__ import annotations

import numpy as np

from crowrow_env.study.ranking import RANKING_RULE, honest_ranks, order, pair_keys
from crowrow_env.study.standings import rank_cell, summarise_policy


def _policy(success: list[float], rmse: list[float], mad: list[float], run: int = 0,
            scenario: str = "s") -> dict:
    return {(scenario, 1_000_500 + i, run): {"is_success": s, "rmse_x_v": r, "mad_omega": m}
            for i, (s, r, m) in enumerate(zip(success, rmse, mad))}


def _values(eps: dict) -> dict:
    return {k: {e: m[k] for e, m in eps.items()} for k in ("is_success", "rmse_x_v",
                                                             "mad_omega")}


def test_neighbours_the_fields_cannot_tell_apart_share_a_rank() -> None:
    rng = np.random.default_rng(1)
    base = rng.uniform(20, 80, 10)  # each field's own difficulty
    eps = {
        "A": _policy([1.0] * 10, list(base), [0.05] * 10),
        # 0.02 px from A on average, noise either way: not told apart
        "B": _policy([1.0] * 10, list(base + rng.normal(0.02, 0.5, 10)), [0.05] * 10),
        "C": _policy([1.0] * 10, list(base + 15.0), [0.05] * 10),  # clearly worse
    }
    ranks = rank_cell({p: summarise_policy(e) for p, e in eps.items()}, eps)
    assert ranks["A"].rank == ranks["B"].rank == 1
    tied = ranks["A"] if ranks["A"].tied_with else ranks["B"]
    assert "all include 0" in tied.why
    assert ranks["C"].rank == 3 and ranks["C"].tied_with is None
    assert "rmse_x_v" in ranks["C"].why  # what told C apart
    assert "share" in RANKING_RULE and "include 0" in RANKING_RULE


def test_one_success_apart_is_not_a_different_rank() -> None:
    """78/80 against 77/80, the same precision: one episode apart shares the rank."""
    rng = np.random.default_rng(2)
    base = list(rng.uniform(20, 30, 80))
    a = [1.0] * 78 + [0.0] * 2
    b = [1.0] * 77 + [0.0] * 3
    eps = {"SpeedAware": _policy(a, base, [0.05] * 80), "PPO": _policy(b, base, [0.05] * 80)}
    ranks = rank_cell({p: summarise_policy(e) for p, e in eps.items()}, eps)
    assert ranks["SpeedAware"].rank == ranks["PPO"].rank == 1


def test_ties_chain_and_equal_keys_share() -> None:
    vals = {n: _values(_policy([1.0] * 4, [10.0, 11.0, 12.0, 13.0], [0.1] * 4))
            for n in ("X", "Y")}
    points = {"X": (0.0, 1.0), "Y": (0.0, 1.0)}
    ranks = honest_ranks(order(points), vals, points)
    assert ranks["X"].rank == ranks["Y"].rank == 1 and "equal" in ranks["Y"].why


def test_a_run_set_is_paired_field_by_field_with_each_run() -> None:
    single = {("s", 1, 0): 1.0, ("s", 2, 0): 2.0}
    runs = {("s", 1, 0): 5.0, ("s", 1, 1): 6.0, ("s", 2, 0): 7.0, ("s", 2, 1): 8.0}
    pa, pb = pair_keys(runs, single)
    assert sorted(pa.items()) == [(("s", 1, 0), 5.0), (("s", 1, 1), 6.0),
                                  (("s", 2, 0), 7.0), (("s", 2, 1), 8.0)]
    assert sorted(pb.items()) == [(("s", 1, 0), 1.0), (("s", 1, 1), 1.0),
                                  (("s", 2, 0), 2.0), (("s", 2, 1), 2.0)]
    # a field only one side has is left out
    pa, pb = pair_keys({("s", 3, 0): 1.0, **single}, single)
    assert set(pa) == set(pb) == {("s", 1, 0), ("s", 2, 0)}
