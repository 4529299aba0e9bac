"""plantlab report: RESULTS.md and a self-contained index.html from experiment, sweep and
benchmark outputs; the docs' tables checked against the reports committed beside them."""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import pytest

from plantlab.cli import main
from plantlab.experiments.framework import run_experiment
from plantlab.experiments.registry import experiment
from plantlab.experiments.robot_arms import tables
from plantlab.report import ReportError, build
from plantlab.report.build import markdown_tables, sweep_summary_markdown
from plantlab.sweeps.config import parse
from plantlab.sweeps.runner import run_sweep

DOCS = Path(__file__).resolve().parent.parent / "docs"


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.links += [v for k, v in attrs if k in ("src", "href") and v]


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    root = tmp_path_factory.mktemp("sources")
    run_experiment(experiment("robot-arms"), root / "arms", progress=False, overrides={
        "robots": ("double-pendulum",), "faults": ("nominal",),
        "controllers": ("computed_torque", "pd_gravity"), "circle": False},
        command=["run", "robot-arms", "--out", "arms"])
    sweep = parse({"sweep": {"name": "masses"},
                   "base": {"scenario": {"duration": 0.5, "plant": {"name": "cartpole"}}},
                   "axis": [{"key": "plant.params.pole_mass", "values": [0.1, -1.0]}]})
    run_sweep(sweep, root / "sweep", workers=1, progress=False)
    bench = root / "bench.json"
    bench.write_text(json.dumps([{"benchmark": "x/steps_per_s", "value": 10.0, "unit": "1/s",
                                  "peer": "bare", "peer_value": 20.0, "ratio": 0.5}]))
    return root


def test_report_has_every_section_and_a_page_that_works_from_disk(sources, tmp_path):
    site = tmp_path / "site"
    done = build([sources / "arms", sources / "sweep", sources / "bench.json"], site)
    assert done["sections"] == ["Experiment robot-arms", "Sweep masses", "Benchmark bench"]
    text = (site / "RESULTS.md").read_text()
    assert "| double-pendulum, computed_torque: RMSE (rad) |" in text  # paper vs physics
    assert "command: plantlab run robot-arms --out arms" in text
    assert "seed: 0" in text and "mujoco " in text
    assert "2 of 2 tasks finished, 1 failed" in text
    assert "| x/steps_per_s | 10 | 1/s | bare | 20 | 0.5 |" in text
    page = (site / "index.html").read_text()
    parser = _Links()
    parser.feed(page)
    assert parser.links and all("://" not in link for link in parser.links)  # no network
    for link in parser.links:
        assert (site / link).is_file(), link
    assert any(link.endswith("double-pendulum_moves.png") for link in parser.links)
    assert "<table>" in page and "<style>" in page
    again = build([sources / "sweep"], site)  # a rebuild replaces the old site's assets
    assert again["files"] == ["RESULTS.md", "index.html"]
    assert [p.name for p in (site / "assets").iterdir()] == [".plantlab-report"]
    foreign = tmp_path / "docs"
    (foreign / "assets").mkdir(parents=True)
    (foreign / "assets" / "logo.png").write_bytes(b"x")
    with pytest.raises(ReportError, match="not a plantlab report's assets"):
        build([sources / "sweep"], foreign)
    assert (foreign / "assets" / "logo.png").is_file()


def test_report_refuses_bad_sources_and_writes_nothing(sources, tmp_path):
    with pytest.raises(ReportError, match="neither an experiment"):
        build([tmp_path], tmp_path / "site")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metrics.json").write_text("{trunc")
    with pytest.raises(ReportError, match="cannot read"):
        build([sources / "arms", broken], tmp_path / "site")
    assert not (tmp_path / "site").exists()
    assert main(["report", str(tmp_path / "nothing"), "--out", str(tmp_path / "s")]) == 2


def test_the_docs_robot_tables_are_the_committed_report_s():
    """docs/robots.md shows, between its report markers, exactly the tables of the run
    committed in docs/reports/robot-arms (and that run's tables.md): a rerun that changes
    a number, or a stale row left in the doc, fails here."""
    report = DOCS / "reports" / "robot-arms"
    record = json.loads((report / "metrics.json").read_text())
    rows = json.loads((report / "runs.json").read_text())
    expected = tables(rows, record["metrics"]["circle"])
    assert (report / "tables.md").read_text() == expected
    doc = (DOCS / "robots.md").read_text()
    begin, end = "<!-- report: docs/reports/robot-arms/tables.md -->", "<!-- /report -->"
    assert doc.count(begin) == 1 and doc.count(end) == 1
    shown = doc.split(begin)[1].split(end)[0].strip()
    assert shown == expected.strip()
    assert len(markdown_tables(shown)) == 3
    assert record["command"].startswith("plantlab run robot-arms") and record["seed"] == 0


def _block(doc: str, source: str) -> str:
    begin, end = f"<!-- report: {source} -->", "<!-- /report -->"
    assert doc.count(begin) == 1, begin
    return doc.split(begin)[1].split(end)[0].strip()


@pytest.mark.parametrize("doc, sweep", [("rehab-arm.md", "rehab-robustness"),
                                        ("pneumatic-study.md", "pneumatic-monte-carlo"),
                                        ("clf-nmpc.md", "helicopter-fl-poles")])
def test_the_docs_sweep_tables_are_the_committed_sweeps_summaries(doc, sweep):
    """A doc's summary table is the case's summary of the sweep committed in
    docs/reports/SWEEP (its sweep.json and results.parquet)."""
    folder = DOCS / "reports" / sweep
    expected = sweep_summary_markdown(folder).strip()
    assert _block((DOCS / doc).read_text(), f"docs/reports/{sweep}") == expected
    record = json.loads((folder / "sweep.json").read_text())
    assert record["command"].startswith(f"plantlab sweep {sweep}")
