"""Closed-loop convergence of IBVS, RIBVS and UVC on a straight row (kinematic harness).

The robot starts 1 m to the left of the row y = 0, heading along it, at v_d = 1.5 m/s:
P is first on the right image column (column primitive). A run converges when the
controller switched to the row primitive and, over the last 20 s of 60 s, the TRUE
features stay valid with |e_x| < 5 px and |e_theta| < 0.02 rad.

Each 60 s run takes ~1.5-3 s; runs are cached per process, so the zeta-sign test reuses
the perturbed RIBVS runs. The whole file takes ~25 s serially, so nothing is marked slow.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from baselines import IBVS, RIBVS, UVC
from crowrow_env.scenario import Scenario
from crowrow_env.study.harness import HarnessConfig, run_closed_loop
from crowrow_env.vision.camera import CameraModel

TRUE_CAM = CameraModel()
W, H = TRUE_CAM.W, TRUE_CAM.H
START = (0.0, 1.0, 0.0)
NOMINAL_CFG = HarnessConfig(start_pose=START)
PERTURBED_CFG = HarnessConfig.from_scenario(Scenario(), start_pose=START, lag=0.3,
                                            noise={"px": 2.0, "rad": 0.01})
#: The same, with noise that moves P off its border (x_v and y_v each by 2 px).
ISOTROPIC_CFG = HarnessConfig.from_scenario(PERTURBED_CFG.scenario, start_pose=START, lag=0.3,
                                            noise={"mode": "isotropic"})
CLASSES = {"IBVS": IBVS, "RIBVS": RIBVS, "UVC": UVC}
WINDOW_S = 20.0


def _summary(trace: dict) -> dict:
    t = trace["t"]
    ft = np.asarray(trace["features_true"])
    prim = np.asarray(trace["primitive"])
    win = t >= t[-1] + trace_dt(trace) - WINDOW_S - 1e-9
    valid = bool(np.all(ft[win, 3] > 0.5))
    w = ft[win]
    return {
        "first_x_v": float(ft[0, 0]),
        "first_valid": bool(ft[0, 3] > 0.5),
        "first_primitive": str(prim[0]),
        "switched": bool(np.any(prim == "row")),
        "window_all_row": bool(np.all(prim[win] == "row")),
        "window_valid": valid,
        "max_abs_e_x": float(np.max(np.abs(w[:, 0]))) if valid else float("nan"),
        "max_abs_e_theta": float(np.max(np.abs(w[:, 2]))) if valid else float("nan"),
        "finite": bool(np.all(np.isfinite(trace["omega"])) and np.all(np.isfinite(trace["x"]))),
        "n": len(t),
    }


def trace_dt(trace: dict) -> float:
    return float(trace["t"][1] - trace["t"][0])


def converged(s: dict) -> bool:
    return bool(
        s["switched"] and s["window_all_row"] and s["window_valid"]
        and s["max_abs_e_x"] < 5.0 and s["max_abs_e_theta"] < 0.02
    )


@functools.cache
def run(name: str, perturbed: bool, seed: int = 0, isotropic: bool = False, **kwargs) -> dict:
    cls = CLASSES[name]
    if perturbed:
        believed = TRUE_CAM.miscalibrated(0.2, np.random.default_rng(seed))
        cfg = ISOTROPIC_CFG if isotropic else PERTURBED_CFG
    else:
        believed, cfg = TRUE_CAM, NOMINAL_CFG
    policy = cls(camera=believed, dt=cfg.scenario.control_dt, v_d=cfg.scenario.v_d, **kwargs)
    trace = run_closed_loop(policy, TRUE_CAM, cfg, seed=seed)
    return _summary(trace)


def _check_start(s: dict) -> None:
    assert s["first_valid"] and s["first_primitive"] == "column"
    assert s["first_x_v"] == pytest.approx(W / 2.0)  # the right column
    assert s["n"] == 6000


@pytest.mark.parametrize("name", ["IBVS", "RIBVS", "UVC"])
def test_nominal_converges(name, record_property):
    s = run(name, False)
    record_property("summary", s)
    print(f"\n[nominal] {name}: {s}")
    _check_start(s)
    assert converged(s), s


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("name", ["RIBVS", "UVC"])
def test_perturbed_robust_controllers_converge(name, seed, record_property):
    s = run(name, True, seed)
    record_property("summary", s)
    print(f"\n[perturbed seed {seed}] {name}: {s}")
    _check_start(s)
    assert converged(s), s


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("name", ["RIBVS", "UVC"])
def test_isotropic_noise_converges(name, seed, record_property):
    """Noise that moves P off its border (2 px on y_v as on x_v): the laws converge as
    with along-border noise (P is moved back along the measured line, not to a corner)."""
    s = run(name, True, seed, isotropic=True)
    record_property("summary", s)
    print(f"\n[isotropic seed {seed}] {name}: {s}")
    _check_start(s)
    assert converged(s), s
    assert converged(run(name, True, seed)) == converged(s)


def test_perturbed_ibvs_report(record_property, capsys):
    """Report only: how often plain IBVS converges under the same perturbations."""
    results = [run("IBVS", True, seed) for seed in range(5)]
    for r in results:
        assert r["finite"] and r["n"] == 6000
    ok = [converged(r) for r in results]
    record_property("ibvs_perturbed_success", f"{sum(ok)}/5")
    with capsys.disabled():
        print(f"\n[report] IBVS perturbed (seeds 0..4): {sum(ok)}/5 converged, per seed {ok}")
        for seed, r in enumerate(results):
            print(f"  seed {seed}: max|e_x|={r['max_abs_e_x']:.3g} px, "
                  f"max|e_theta|={r['max_abs_e_theta']:.3g} rad, row={r['window_all_row']}")


@pytest.mark.parametrize("seed", range(3))
def test_ribvs_zeta_sign(seed, record_property):
    """The literal Eq. (13) sign mix (zeta_sign = -1) does not converge where the
    default sign does."""
    good = run("RIBVS", True, seed)
    bad = run("RIBVS", True, seed, zeta_sign=-1.0)
    record_property("flipped", bad)
    print(f"\n[zeta sign, seed {seed}] default={converged(good)} flipped={bad}")
    assert converged(good), good
    assert bad["finite"]
    assert not converged(bad), bad


def test_classic_rows_report(record_property, capsys):
    """Report only: the paper's classic rows (rows="classic") in closed loop."""
    results = {}
    for name in ("IBVS", "RIBVS", "UVC"):
        s = run(name, False, rows="classic")
        assert s["finite"] and s["n"] == 6000
        results[name] = s
    record_property("classic", {k: converged(v) for k, v in results.items()})
    with capsys.disabled():
        print("\n[report] classic rows, nominal camera:")
        for name, s in results.items():
            print(f"  {name}: converged={converged(s)}, max|e_x|={s['max_abs_e_x']:.3g} px, "
                  f"max|e_theta|={s['max_abs_e_theta']:.3g} rad")
