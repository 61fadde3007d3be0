"""``leaderboard.png``: per track (a row of panels) the success rate and the IQM of RMSE
x_v per scenario and policy (bars with their 95% intervals as whiskers), and the
performance profiles of RMSE x_v and MAD ω over all the track's episodes (rliable's
score distributions with their stratified bootstrap bands: the fraction of runs x fields
whose value is at most τ, so higher curves are better).

Every policy keeps one colour on every track (its place in the sorted list of all the
leaderboard's policies), every panel has a legend, a bar of height zero is drawn as a
marker with its value written above, and each legend entry starts with the policy's
overall rank on that track (``#1 RIBVS``; a shared rank appears twice).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from crowrow_env.study.outputs import atomic_savefig
from crowrow_env.study.stats import RNG_SEED, _seeded

#: Bootstrap resamples of a performance profile's band.
PROFILE_RESAMPLES = 200


def policy_colours(table: Mapping[str, Any]) -> dict[str, Any]:
    """One colour per policy name, the same on every track."""
    import matplotlib

    names = sorted({n for t in table["tracks"].values() for c in t["scenarios"].values()
                    for n in c["policies"]})
    cmap = matplotlib.colormaps["tab10"]
    return {n: cmap(i % 10) for i, n in enumerate(names)}


def _episode_values(track: Mapping[str, Any], name: str, key: str) -> dict[str, list[float]]:
    out = {}
    for sc, c in track["scenarios"].items():
        p = c["policies"].get(name)
        if p is not None:
            out[sc] = [np.nan if e["metrics"].get(key) is None else e["metrics"][key]
                       for e in p["episodes"]]
    return out


def profiles(track: Mapping[str, Any], key: str
             ) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(τ grid, profile per policy, 95% band per policy) of ``key`` on one track:
    ``rliable.library.create_performance_profile`` with the fraction of finite values
    <= τ (a lower-is-better metric)."""
    from rliable import library as rly

    from crowrow_env.study.stats import _strata

    names = sorted({n for c in track["scenarios"].values() for n in c["policies"]})
    scores = {n: _strata(_episode_values(track, n, key)) for n in names}
    scores = {n: s for n, s in scores.items() if np.isfinite(s).any()}
    finite = np.concatenate([s[np.isfinite(s)] for s in scores.values()]) if scores \
        else np.array([0.0, 1.0])
    hi = float(np.nanpercentile(finite, 98)) if finite.size else 1.0
    taus = np.linspace(0.0, max(hi, 1e-9) * 1.05, 60)

    def at_most(s: np.ndarray, tau_list: np.ndarray) -> np.ndarray:
        a = np.sort(s[np.isfinite(s)])
        if not a.size:
            return np.full(len(tau_list), np.nan)
        return np.searchsorted(a, tau_list, side="right") / a.size

    if not scores:
        return taus, {}, {}
    with _seeded(RNG_SEED):
        prof, cis = rly.create_performance_profile(scores, taus, custom_profile_func=at_most,
                                                   reps=PROFILE_RESAMPLES)
    return taus, prof, cis


def _bars(ax: Any, track: Mapping[str, Any], key: str, colours: Mapping[str, Any],
          labels: Mapping[str, str], rate: bool) -> None:
    scen = list(track["scenarios"])
    names = sorted({n for c in track["scenarios"].values() for n in c["policies"]})
    width = 0.8 / max(1, len(names))
    for j, name in enumerate(names):
        vals, lo, hi = [], [], []
        for sc in scen:
            st = track["scenarios"][sc]["policies"].get(name, {}).get("metrics", {}).get(
                key, {}).get("whole") or {}
            v, ci = st.get("value"), st.get("ci95")
            vals.append(np.nan if v is None else v)
            lo.append(0.0 if v is None or ci is None else v - ci[0])
            hi.append(0.0 if v is None or ci is None else ci[1] - v)
        x = np.arange(len(scen)) + (j - (len(names) - 1) / 2) * width
        bars = ax.bar(x, vals, width, yerr=[lo, hi], capsize=2, color=colours[name],
                      label=labels.get(name, name), edgecolor="black", linewidth=0.4)
        zero = [i for i, v in enumerate(vals) if v == 0]
        ax.plot(x[zero], np.zeros(len(zero)), linestyle="none", marker="_", markersize=9,
                markeredgewidth=2.5, color=colours[name])
        ax.bar_label(bars, labels=["" if not np.isfinite(v) else f"{v:.2g}" for v in vals],
                     fontsize=6, padding=2)
    ax.set_xticks(np.arange(len(scen)), scen, fontsize=8, rotation=20)
    if rate:
        ax.set_ylim(0, 1.2)
    ax.grid(axis="y", alpha=0.3)


def _draw_track(axes: Any, tname: str, track: Mapping[str, Any],
                colours: Mapping[str, Any], profs: Mapping[str, Any]) -> None:
    """The four panels of one track on a row of ``axes`` (``profs``: its profiles)."""
    from crowrow_env.study.report import track_set

    ms = track_set(track)
    labels = {r["policy"]: f"#{r['rank']} {r['policy']}" for r in track["overall"]}
    for col, (key, title, rate) in enumerate(ms.bars):
        _bars(axes[col], track, key, colours, labels, rate=rate)
        axes[col].set_title(f"{tname}: {title}", fontsize=10)
    for col, (key, unit) in enumerate(ms.profiles, start=2):
        ax = axes[col]
        taus, prof, cis = profs[key]
        for name in sorted(prof, key=lambda n: labels.get(n, n)):
            ax.plot(taus, prof[name], color=colours[name], label=labels.get(name, name))
            ax.fill_between(taus, cis[name][0], cis[name][1], color=colours[name],
                            alpha=0.15, linewidth=0)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel(f"τ ({unit})", fontsize=8)
        ax.set_ylabel(f"fraction with {key} ≤ τ", fontsize=8)
        ax.set_title(f"{tname}: performance profile of {key}", fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes:
        handles, names = ax.get_legend_handles_labels()
        order = sorted(range(len(names)), key=lambda i: names[i])
        ax.legend([handles[i] for i in order], [names[i] for i in order], fontsize=7,
                  loc="best")


def _figure(table: Mapping[str, Any], tracks: list[tuple[str, Any]],
            profs: Mapping[str, Mapping[str, Any]]) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = policy_colours(table)
    fig, axes = plt.subplots(len(tracks), 4, figsize=(22, 3.8 * len(tracks) + 0.8),
                             squeeze=False)
    for row, (tname, track) in enumerate(tracks):
        _draw_track(axes[row], tname, track, colours, profs[tname])
    fig.suptitle(f"crowrow leaderboard: {table['n_seeds']} test-block fields per run, "
                 f"miscalibrate {table['miscalibrate']}"
                 f"{', quick' if table['quick'] else ''} (legend: #overall rank on the track)")
    fig.tight_layout()
    return fig


def leaderboard_plot(table: Mapping[str, Any], path: Path) -> dict[str, bytes]:
    """Write ``leaderboard.png``, every track (module docstring); returns each track's
    row of panels alone as PNG bytes (for the HTML page)."""
    import io

    import matplotlib.pyplot as plt

    from crowrow_env.study.report import track_set

    profs = {t: {k: profiles(tr, k) for k, _ in track_set(tr).profiles}
             for t, tr in table["tracks"].items()}
    fig = _figure(table, list(table["tracks"].items()), profs)
    try:
        atomic_savefig(fig, path, dpi=90)
    finally:
        plt.close(fig)
    pngs = {}
    for tname, track in table["tracks"].items():
        fig = _figure(table, [(tname, track)], profs)
        buf = io.BytesIO()
        try:
            fig.savefig(buf, format="png", dpi=80)
        finally:
            plt.close(fig)
        pngs[tname] = buf.getvalue()
    return pngs
