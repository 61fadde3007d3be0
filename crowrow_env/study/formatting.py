"""How the study's tables name their columns and write their numbers.

* :func:`column_names`: a column per policy spec, named by its last name unless two share
  it;
* :func:`clean`: a metric as a JSON value (NaN, inf and None become ``null``);
* :func:`mean_ci`: ``mean [lo, hi]`` of a metric summary (Table I's cells);
* :func:`short`: a number in a few significant digits (the leaderboard's cells).
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any


def column_names(specs: tuple[str, ...]) -> dict[str, str]:
    """Column name per spec: its last name (``baselines:RIBVS`` -> ``RIBVS``), or the
    whole spec where two specs share a last name, so that no column overwrites another."""
    short_names = {spec: spec.rsplit(":", 1)[-1].rsplit(".", 1)[-1] for spec in specs}
    counts = Counter(short_names.values())
    return {spec: (name if counts[name] == 1 else spec) for spec, name in short_names.items()}


def clean(x: Any) -> float | None:
    """``x`` as a float, or None (JSON ``null``) for None, NaN and +-inf."""
    return None if x is None or not math.isfinite(float(x)) else float(x)


def mean_ci(stat: dict[str, Any] | None, n_seeds: int | None = None) -> str:
    """``mean [lo, hi]`` (the 95% interval); with ``n_seeds``, ``(n of N)`` where fewer
    episodes had a value."""
    if stat is None:
        return "n/a"
    m, ci = stat["mean"], stat["ci95"]
    if m is None:
        return "n/a"
    digits = 2 if abs(m) >= 10 else 4
    text = f"{m:.{digits}f}" + (f" [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"
                                if ci is not None else "")
    if n_seeds is not None and stat["n"] < n_seeds:
        text += f" ({stat['n']} of {n_seeds})"
    return text


def short(x: float | None) -> str:
    """``x`` in 2 decimals (|x| >= 10), 3 significant digits, or 1 in exponent form
    (|x| < 1e-3); ``n/a`` for None."""
    if x is None:
        return "n/a"
    return f"{x:.2f}" if abs(x) >= 10 else f"{x:.3g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.1e}"
