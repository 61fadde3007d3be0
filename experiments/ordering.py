"""Why the paper's ordering does or does not hold: the study's metrics under one change
at a time (Jacobian rows, actuator lag, miscalibration, feed-forward, feature source),
for each controller.

    python experiments/ordering.py --seeds 10 --dynamics kinematic --out results/ordering
    python experiments/ordering.py --seeds 5 --dynamics pybullet --experiments rows
    python experiments/ordering.py --seeds 5 --dynamics pybullet --experiments sources

Every run uses the ``paper`` scenario's test seeds. All experiments but ``sources`` use
geometry features (the perception column is ``crowrow reproduce`` itself), so that the
differences come from the control loop; ``sources`` removes the feature errors one at a
time, from 640x480 perception down to noise-free geometry on flat ground. Writes
``ordering.md`` and ``ordering.json`` under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from tqdm import tqdm

from crowrow_env.scenario import load_scenario  # noqa: E402
from crowrow_env.study.evaluation import aggregate, block_seeds, evaluate  # noqa: E402

CONTROLLERS = ("baselines:IBVS", "baselines:RIBVS", "baselines:UVC")
METRICS = (("rmse_x_v", "RMSE x_v (px)"), ("rmse_theta_v", "RMSE θ_v (rad)"),
           ("mad_omega", "MAD ω (rad/s)"), ("steady_mad_omega", "MAD ω, 2nd half (rad/s)"),
           ("is_success", "success"))

_QUIET = {"noise": {"px": 0.0, "rad": 0.0}}
#: experiment -> variant -> (scenario overrides, policy kwargs[, env kwargs])
EXPERIMENTS: dict[str, dict[str, tuple[dict[str, Any], ...]]] = {
    "rows": {"exact rows": ({}, {}), "classic rows": ({}, {"rows": "classic"})},
    "lag": {f"λ = {lam:g} s": ({"lag": [lam, lam]}, {}) for lam in (0.0, 0.1, 0.3, 0.5)},
    "miscalibration": {"true camera": ({"miscalibration": 0.0}, {}),
                       "20% miscalibrated": ({}, {})},
    "feedforward": {"with J_v v_d": ({}, {}), "Eq. (13), without": ({}, {"feedforward": False})},
    "sources": {
        "perception, 640×480": ({}, {}, {"feature_source": "perception"}),
        "geometry, 2 px / 0.01 rad noise": ({}, {}),
        "geometry, no noise": (_QUIET, {}),
        "geometry, no noise, flat ground": ({**_QUIET, "field": {"terrain_roughness": 0.0}},
                                            {}),
    },
}


def _job(args: tuple[str, str, str, int, dict[str, Any], dict[str, Any]]) -> tuple:
    import crowrow_env  # noqa: F401

    exp, variant, spec, seed, env_kwargs, pol_kwargs = args
    (res,) = evaluate(spec, seeds=[seed], env_kwargs=env_kwargs, policy_kwargs=pol_kwargs)
    return exp, variant, spec, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10)
    from crowrow_env.env import DYNAMICS

    ap.add_argument("--dynamics", default="kinematic", choices=list(DYNAMICS))
    ap.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS),
                    choices=list(EXPERIMENTS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/ordering"))
    args = ap.parse_args()
    seeds = block_seeds(load_scenario("paper"), args.seeds, "dev")
    jobs = []
    for exp in args.experiments:
        for variant, (over, pk, *extra) in EXPERIMENTS[exp].items():
            env_kwargs = {"scenario": "paper", "scenario_overrides": over or None,
                          "feature_source": "geometry", "dynamics": args.dynamics,
                          **(extra[0] if extra else {})}
            jobs += [(exp, variant, spec, s, env_kwargs, pk) for spec in CONTROLLERS
                     for s in seeds]
    results: dict[tuple[str, str, str], list] = {}
    with ProcessPoolExecutor(args.workers, mp_context=mp.get_context("spawn")) as pool:
        for exp, variant, spec, res in tqdm(pool.map(_job, jobs), total=len(jobs)):
            res.trace = {}
            results.setdefault((exp, variant, spec), []).append(res)
    rows = []
    lines = [f"Paper scenario, {args.dynamics} dynamics, geometry features unless the "
             "variant says otherwise, "
             f"{len(seeds)} test seeds (mean ± 95% CI).", ""]
    for exp in args.experiments:
        lines += [f"### {exp}", "", "| variant | controller | " +
                  " | ".join(lab for _, lab in METRICS) + " |",
                  "|---|---|" + "---|" * len(METRICS)]
        for variant in EXPERIMENTS[exp]:
            for spec in CONTROLLERS:
                agg = aggregate(results[(exp, variant, spec)])
                cells = []
                for key, _ in METRICS:
                    m, ci = agg[key]["mean"], agg[key]["ci95"]
                    cells.append(f"{m:.3g} ± {ci:.2g}")
                name = spec.split(":")[1]
                lines.append(f"| {variant} | {name} | " + " | ".join(cells) + " |")
                rows.append({"experiment": exp, "variant": variant, "controller": name,
                             "metrics": {k: agg[k] for k, _ in METRICS}})
        lines.append("")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ordering.md").write_text("\n".join(lines), encoding="utf-8")
    (args.out / "ordering.json").write_text(json.dumps(rows, indent=2), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
