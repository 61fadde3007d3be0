"""The perception's significance gate, a contrario: how many lines as well supported as a
detection would unstructured points give (:class:`~crowrow_env.vision.perception.RowDetector`'s
``max_nfa``)."""

from __future__ import annotations

import math


def log_nfa(n: int, k: int, p: float, n_tests: int) -> float:
    """ln of the number of false alarms of a line with ``k`` inliers among ``n`` points
    when each point is an inlier by chance with probability ``p``, over ``n_tests``
    hypotheses: ln n_tests + ln P(Binomial(n, p) >= k), the tail bounded by Chernoff's
    exp(-n KL(k/n || p)) (an upper bound, so the gate errs towards rejecting). 0 < p < 1
    is clipped to [1e-6, 1 - 1e-6]; ``k <= n p`` gives ln n_tests (no evidence)."""
    if n <= 0 or k <= 0:
        return math.log(max(n_tests, 1))
    p = min(max(p, 1e-6), 1.0 - 1e-6)
    q = min(k / n, 1.0)
    if q <= p:
        return math.log(max(n_tests, 1))
    kl = q * math.log(q / p)
    if q < 1.0:
        kl += (1.0 - q) * math.log((1.0 - q) / (1.0 - p))
    return math.log(max(n_tests, 1)) - n * kl
