"""``leaderboard.html`` in a real headless Chromium (Debian's ``chromium``, driven by
Playwright): every track renders, its tables sort, the page makes no request and logs
no error; and the plot's colours, legends, zero bars and ranks."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from crowrow_env.study.cli import main
from crowrow_env.study.report import write_outputs

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]
CONFIG = """
seeds: 3
miscalibrate: camera
tracks:
  features:
    description: "geometry features, kinematic plant"
    env: {obs_type: features, feature_source: geometry, dynamics: kinematic}
    scenarios: [paper, nominal]
    policies: [baselines:RIBVS, baselines:UVC, baselines:IBVS, agents:PPOFeatures]
    reference: baselines:RIBVS
  other:
    description: "a second track"
    env: {obs_type: features, feature_source: geometry, dynamics: kinematic}
    scenarios: [nominal]
    policies: [baselines:RIBVS, baselines:UVC]
    reference: baselines:RIBVS
quick: {seeds: 3, duration: 2.0, scenarios: {features: [paper, nominal], other: [nominal]}}
"""


@pytest.fixture(scope="module")
def page_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("html")
    (tmp / "board.yaml").write_text(CONFIG)
    assert main(["leaderboard", "--config", str(tmp / "board.yaml"), "--quick", "--workers",
                 "2", "--no-progress", "--out", str(tmp / "out")]) == 0
    return tmp / "out"


def test_the_page_is_self_contained(page_dir: Path) -> None:
    html = (page_dir / "leaderboard.html").read_text(encoding="utf-8")
    assert "<style>" in html and "<script>" in html
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", html)  # no CDN, no server
    assert "<link" not in html and "data:image/png;base64," in html
    table = json.loads((page_dir / "leaderboard.json").read_text())
    for p in table["policies"].values():  # per policy its spec, runs and hashes
        assert p["spec"] in html
        for run in p["runs"]:
            if run["sha256"]:
                assert run["sha256"] in html


@pytest.mark.skipif(not CHROMIUM.exists(),
                    reason="needs Debian's chromium at /usr/bin/chromium "
                           "(apt-get install chromium)")
def test_the_page_renders_sorts_and_logs_no_error_in_chromium(page_dir: Path) -> None:
    from playwright.sync_api import sync_playwright

    table = json.loads((page_dir / "leaderboard.json").read_text())
    errors: list[str] = []
    requests: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: None if r.url.startswith(("file:", "data:"))
                    else requests.append(r.url))
            page.goto((page_dir / "leaderboard.html").resolve().as_uri())
            tracks = page.locator("section.track")
            assert tracks.count() == len(table["tracks"])
            for tname, track in table["tracks"].items():
                sec = page.locator(f'section.track[data-track="{tname}"]')
                assert sec.is_visible()
                overall = sec.locator("table.overall tbody tr")
                assert overall.count() == len(track["overall"])
                img = sec.locator("img")
                assert img.evaluate("i => i.complete && i.naturalWidth > 0")
                assert sec.locator("table.scenario").count() == len(track["scenarios"])
            # sorting: the features track's nominal table by RMSE x_v, both ways
            tbl = page.locator("section.track[data-track=features] table.scenario").nth(1)
            head = tbl.locator("th", has_text=re.compile(r"^RMSE x_v \(px\)$"))
            col = tbl.locator("th").all_inner_texts().index("RMSE x_v (px)")

            def column() -> list[float]:
                vals = tbl.locator("tbody tr").evaluate_all(
                    f"rows => rows.map(r => r.cells[{col}].getAttribute('data-v'))")
                return [float(v) for v in vals]

            head.click()
            up = column()
            assert up == sorted(up) and len(up) == 4
            head.click()
            down = column()
            assert down == sorted(up, reverse=True)
            # the policy names follow their rows
            names = tbl.locator("tbody tr td:nth-child(2)").all_inner_texts()
            cell = table["tracks"]["features"]["scenarios"]["nominal"]["policies"]
            by_value = sorted(cell, key=lambda n: -cell[n]["metrics"]["rmse_x_v"]["whole"][
                "value"])
            assert [n.split(" ")[0] for n in names] == by_value
        finally:
            browser.close()
    assert errors == [] and requests == []


def test_the_plot_keeps_colours_legends_zero_bars_and_ranks(page_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from crowrow_env.study.leaderboard_plot import _figure, policy_colours, profiles

    table = json.loads((page_dir / "leaderboard.json").read_text())
    profs = {t: {k: profiles(tr, k) for k in ("rmse_x_v", "mad_omega")}
             for t, tr in table["tracks"].items()}
    fig = _figure(table, list(table["tracks"].items()), profs)
    colours = policy_colours(table)
    seen: dict[str, set] = {}
    for row, track in zip(fig.axes[::4], table["tracks"].values()):
        ranks = {r["policy"]: r["rank"] for r in track["overall"]}
        for ax in fig.axes[fig.axes.index(row):fig.axes.index(row) + 4]:
            legend = ax.get_legend()
            assert legend is not None, ax.get_title()  # a legend on every panel
            labels = [t.get_text() for t in legend.get_texts()]
            assert sorted(labels) == sorted(f"#{ranks[n]} {n}" for n in ranks)
        for patch in row.patches:  # success bars: one colour per policy
            name = patch.get_label()
            if name and not name.startswith("_"):
                seen.setdefault(name.split(" ", 1)[1], set()).add(patch.get_facecolor())
    for name, cols in seen.items():
        assert cols == {matplotlib.colors.to_rgba(colours[name])}, name
    # a zero-height bar (a success rate of 0) is drawn as a marker at 0, its value written
    zero = [(tname, sc, n) for tname, t in table["tracks"].items()
            for sc, c in t["scenarios"].items() for n, p in c["policies"].items()
            if p["metrics"]["is_success"]["whole"]["value"] == 0]
    ax0 = fig.axes[0]
    markers = [ln for ln in ax0.lines if ln.get_marker() == "_" and len(ln.get_xdata())]
    texts = [t.get_text() for t in ax0.texts]
    if any(z[0] == "features" for z in zero):
        assert markers and "0" in texts


def test_write_outputs_makes_the_screenshot_source(page_dir: Path, tmp_path: Path) -> None:
    table = json.loads((page_dir / "leaderboard.json").read_text())
    written = write_outputs(table, tmp_path)
    assert {p.name for p in written} == {"leaderboard.md", "leaderboard.json",
                                         "leaderboard.html", "leaderboard.png"}
