"""A short run of ``crowrow reproduce`` writes a well-formed table, JSON and figures."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from crowrow_env.study.cli import main
from crowrow_env.study.reproduce import PAPER_TABLE1, TABLE1_SCHEMA, _names


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("paper")
    rc = main(["reproduce", "--seeds", "2", "--duration", "2", "--workers", "2",
               "--image-size", "160", "120", "--out", str(out), "--no-progress"])
    assert rc == 0
    return out


def test_short_reproduce_writes_all_outputs(short_run: Path) -> None:
    for name in ("table1.md", "table1.json", "fig6.png", "fig7.png", "fig8.png"):
        f = short_run / name
        assert f.exists() and f.stat().st_size > 0, name
    for name in ("fig6.png", "fig7.png", "fig8.png"):
        assert (short_run / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_table1_json_matches_its_schema_and_content(short_run: Path) -> None:
    table = json.loads((short_run / "table1.json").read_text())
    jsonschema.validate(table, TABLE1_SCHEMA)
    assert set(table["controllers"]) == {"IBVS", "RIBVS", "UVC"}
    assert table["paper"] == PAPER_TABLE1
    assert table["seeds"] == [1_000_000, 1_000_001]  # the dev block
    for c in table["controllers"].values():
        for key, st in c["metrics"].items():  # [lo, hi] around the mean, in range
            if st["ci95"] is not None:
                lo, hi = st["ci95"]
                assert lo <= st["mean"] <= hi and lo >= 0.0, key
                if key in ("is_success", "terminated", "detection_rate"):
                    assert hi <= 1.0, key
        assert len(c["episodes"]) == 2
        assert c["metrics"]["rmse_x_v"]["n"] == 2
        assert c["metrics"]["rmse_x_v"]["mean"] > 0
        assert 0 <= c["metrics"]["reach_time"]["n"] <= 2  # NaN where the row is not reached
        assert c["metrics"]["steady_mad_omega"]["n"] >= 1  # the run's second half


def test_schema_rejects_a_malformed_table(short_run: Path) -> None:
    table = json.loads((short_run / "table1.json").read_text())
    del table["controllers"]["RIBVS"]["metrics"]["rmse_x_v"]["ci95"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(table, TABLE1_SCHEMA)


def test_markdown_table_has_ours_beside_the_papers(short_run: Path) -> None:
    md = (short_run / "table1.md").read_text()
    assert md.startswith("# Table I reproduced: scenario `paper`")
    assert "| RMSE x_v | px |" in md and "76.92" in md and "RIBVS (paper)" in md
    assert "plants damaged" in md
    assert "| reach time (first row primitive) | s |" in md and "MAD ω, second half" in md


def exploding_policy(env, **kwargs):  # noqa: ANN001, ANN201 - a policy factory that fails
    raise RuntimeError("boom")


def test_a_failing_episode_is_reported_and_the_others_kept(tmp_path: Path) -> None:
    out = tmp_path / "partial"
    rc = main(["reproduce", "--seeds", "1", "--duration", "1", "--workers", "1",
               "--feature-source", "geometry", "--dynamics", "kinematic", "--policies",
               "baselines:UVC", "tests.study.test_reproduce:exploding_policy", "--out", str(out),
               "--no-progress"])
    assert rc == 1
    table = json.loads((out / "table1.json").read_text())
    jsonschema.validate(table, TABLE1_SCHEMA)
    assert table["controllers"]["UVC"]["metrics"]["rmse_x_v"]["n"] == 1
    assert table["controllers"]["exploding_policy"]["episodes"] == []
    (err,) = table["errors"]
    assert err["spec"].endswith("exploding_policy") and "boom" in err["error"]
    assert "FAILED" in (out / "table1.md").read_text()


def test_short_sweep_writes_plot_and_json(tmp_path: Path) -> None:
    rc = main(["sweep", "--speeds", "1", "2.5", "--seeds", "1", "--duration", "1",
               "--dynamics", "kinematic", "--workers", "1", "--out", str(tmp_path),
               "--no-progress"])
    assert rc == 0
    assert (tmp_path / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = json.loads((tmp_path / "sweep.json").read_text())
    assert sorted({(r["v_d"], r["controller"]) for r in rows}) == sorted(
        (v, c) for v in (1.0, 2.5) for c in ("IBVS", "RIBVS", "UVC"))
    assert all(r["rmse_x_v"]["mean"] > 0 and r["rmse_x_v"]["n"] == 1 for r in rows)


def test_column_names_never_collide() -> None:
    names = _names(("baselines:UVC", "agents.ppo:Policy", "agents.sac:Policy",
                    "pkg.mod:Outer.Inner"))
    assert names == {"baselines:UVC": "UVC", "agents.ppo:Policy": "agents.ppo:Policy",
                     "agents.sac:Policy": "agents.sac:Policy", "pkg.mod:Outer.Inner": "Inner"}


@pytest.mark.parametrize(("args", "message"), [
    (["--seeds", "0"], "--seeds: must be >= 1"),
    (["--duration", "-1"], "--duration: must be finite and > 0"),
    (["--duration", "nan"], "--duration: must be finite and > 0"),
    (["--image-size", "0", "0"], "--image-size: must be in [8, 4096]"),
    (["--workers", "0"], "--workers: must be >= 1"),
    (["--scenario", "nope"], "unknown scenario 'nope'"),
    (["--policies", "nope"], "policy spec must look like"),
    (["--policies", "baselines:Nope"], "'baselines' has no 'Nope'"),
    (["--seeds", "100000000"], "only 500 dev seeds"),
])
def test_bad_arguments_fail_before_any_episode(args: list[str], message: str, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", *args, "--out", str(out), "--no-progress"])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_evaluate_titles_its_table_for_what_it_is() -> None:
    """Arbitrary policies get no "Table I reproduced" title and no empty paper column."""
    from crowrow_env.study.reproduce import table_markdown

    base = {"scenario": "nominal", "feature_source": "geometry", "dynamics": "kinematic",
            "v_d": 1.5, "duration": 2.0, "seeds": [1_000_000], "paper": PAPER_TABLE1,
            "elapsed_s": 1.0, "errors": []}
    st = {"mean": 0.5, "ci95": [0.1, 0.9], "n": 2}
    ctrl = {"metrics": {"rmse_x_v": st}, "episodes": []}
    md = table_markdown({**base, "controllers": {"PPOFeatures": ctrl, "RIBVS": ctrl}})
    assert md.startswith("# Policy evaluation (Table I metrics): scenario `nominal`")
    assert "PPOFeatures (paper)" not in md and "RIBVS (paper)" in md
    assert "| RMSE x_v | px | 0.5000 [0.1000, 0.9000] | 0.5000 [0.1000, 0.9000] | 35.06 |" in md
    paper = table_markdown({**base, "scenario": "paper", "controllers": {"RIBVS": ctrl}})
    assert paper.startswith("# Table I reproduced")
