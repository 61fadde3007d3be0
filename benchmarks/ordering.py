"""Why the paper's ordering does or does not hold: the study's metrics under one change
at a time (Jacobian rows, actuator lag, miscalibration, speed), for each controller.

    python benchmarks/ordering.py --seeds 10 --dynamics kinematic --out results/ordering
    python benchmarks/ordering.py --seeds 5 --dynamics pybullet --experiments rows

Every run uses the ``paper`` scenario's test seeds and geometry features (the
perception column is ``crowrow reproduce`` itself), so that the differences come from
the control loop. Writes ``ordering.md`` and ``ordering.json`` under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from crowrow_env.evaluation import aggregate, evaluate, test_seeds  # noqa: E402
from crowrow_env.scenario import load_scenario  # noqa: E402

CONTROLLERS = ("baselines:IBVS", "baselines:RIBVS", "baselines:UVC")
METRICS = (("rmse_x_v", "RMSE x_v (px)"), ("rmse_theta_v", "RMSE θ_v (rad)"),
           ("mad_omega", "MAD ω (rad/s)"), ("is_success", "success"))

#: experiment -> variant -> (scenario overrides, policy kwargs)
EXPERIMENTS: dict[str, dict[str, tuple[dict[str, Any], dict[str, Any]]]] = {
    "rows": {"exact rows": ({}, {}), "classic rows": ({}, {"rows": "classic"})},
    "lag": {f"λ = {lam:g} s": ({"lag": [lam, lam]}, {}) for lam in (0.0, 0.1, 0.3, 0.5)},
    "miscalibration": {"true camera": ({"miscalibration": 0.0}, {}),
                       "20% miscalibrated": ({}, {})},
    "feedforward": {"with J_v v_d": ({}, {}), "Eq. (13), without": ({}, {"feedforward": False})},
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
    ap.add_argument("--dynamics", default="kinematic", choices=["kinematic", "pybullet"])
    ap.add_argument("--experiments", nargs="+", default=list(EXPERIMENTS),
                    choices=list(EXPERIMENTS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/ordering"))
    args = ap.parse_args()
    seeds = test_seeds(load_scenario("paper"), args.seeds)
    jobs = []
    for exp in args.experiments:
        for variant, (over, pk) in EXPERIMENTS[exp].items():
            env_kwargs = {"scenario": "paper", "scenario_overrides": over or None,
                          "feature_source": "geometry", "dynamics": args.dynamics}
            jobs += [(exp, variant, spec, s, env_kwargs, pk) for spec in CONTROLLERS
                     for s in seeds]
    results: dict[tuple[str, str, str], list] = {}
    with ProcessPoolExecutor(args.workers, mp_context=mp.get_context("spawn")) as pool:
        for exp, variant, spec, res in tqdm(pool.map(_job, jobs), total=len(jobs)):
            res.trace = {}
            results.setdefault((exp, variant, spec), []).append(res)
    rows = []
    lines = [f"Paper scenario, geometry features, {args.dynamics} dynamics, "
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
