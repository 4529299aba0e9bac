"""plantlab report: RESULTS.md and a self-contained index.html from experiment, sweep and
benchmark outputs; the docs' tables checked against the reports committed beside them."""

from __future__ import annotations

import json
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from plantlab.cli import main
from plantlab.experiments.framework import run_experiment
from plantlab.experiments.registry import experiment
from plantlab.experiments.tables import tables_markdown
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


REPORTS = sorted(p.parent for p in (DOCS / "reports").glob("*/metrics.json"))
MARKER = re.compile(r"^<!-- report: docs/reports/([\w-]+)#([\w-]+) -->$", re.M)


@pytest.mark.parametrize("folder", REPORTS, ids=[f.name for f in REPORTS])
def test_the_docs_tables_are_the_committed_experiment_runs(folder):
    """Every block of an experiment run committed in docs/reports/NAME is shown, exactly,
    in one doc between ``<!-- report: docs/reports/NAME#KEY -->`` and ``<!-- /report -->``
    (rebuilt from the run's ``metrics.json`` and files by the experiment's ``tables``, and
    equal to the run's ``tables.md``): a rerun that changes a number, or a stale row left
    in a doc, fails here."""
    record = json.loads((folder / "metrics.json").read_text())
    assert record["command"].startswith(f"plantlab run {record['experiment']}")
    assert record["seed"] == 0 and not record["quick"]
    blocks = experiment(record["experiment"]).tables(folder)
    assert (folder / "tables.md").read_text() == tables_markdown(blocks)
    docs = {doc.name: doc.read_text() for doc in DOCS.glob("*.md")}
    for key, expected in blocks.items():
        shown = [_block(text, f"docs/reports/{folder.name}#{key}")
                 for text in docs.values() if f"docs/reports/{folder.name}#{key} " in text]
        assert shown == [expected.strip()], key
        assert markdown_tables(expected), key


def test_every_docs_report_marker_names_a_committed_block():
    """No doc shows a block that no committed run has (a renamed or dropped table)."""
    for doc in DOCS.glob("*.md"):
        for name, key in MARKER.findall(doc.read_text()):
            folder = DOCS / "reports" / name
            blocks = experiment(json.loads((folder / "metrics.json").read_text())[
                "experiment"]).tables(folder)
            assert key in blocks, f"{doc.name}: {name}#{key}"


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
