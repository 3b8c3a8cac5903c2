"""The report: self-contained HTML that parses and embeds every figure it names, a Markdown
summary, comparison.csv and summary.json; built from finished runs and observed CSVs."""

from __future__ import annotations

import base64
import json
from html.parser import HTMLParser
from typing import TYPE_CHECKING

import pandas as pd
import pytest

from comparison import CLAIMS, report_from_sources
from comparison._synthetic import queue_table, write_run_dir
from mchca import OptionError, load_topology
from mchca._cli import main

if TYPE_CHECKING:
    from pathlib import Path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
REQUIRED_COLUMNS = {
    "detector",
    "position_m",
    "onset_ca_min",
    "onset_sumo_min",
    "onset_diff_min",
    "geh_share_lt5",
    "rmse_density",
    "theil_u_speed",
}


class _Collector(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.figures: dict[str, list[str]] = {}
        self.current: str | None = None
        self.external: list[str] = []
        self.tables = 0
        self.open_tags: list[str] = []

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        if tag not in {"img", "meta", "br"}:
            self.open_tags.append(tag)
        if tag == "figure":
            self.current = attributes["data-name"]
            self.figures[self.current] = []
        if tag == "img":
            assert self.current is not None, "an image outside a figure"
            self.figures[self.current].append(attributes["src"])
        if tag == "table":
            self.tables += 1
        for name in ("src", "href"):
            value = attributes.get(name) or ""
            if value.startswith(("http:", "https:", "//")) or (tag == "link"):
                self.external.append(value)

    def handle_endtag(self, tag):
        assert self.open_tags, f"unbalanced </{tag}>"
        assert self.open_tags[-1] == tag, f"unbalanced </{tag}>"
        self.open_tags.pop()
        if tag == "figure":
            self.current = None


def check_report(html_path: Path) -> dict:
    """Assert the report parses and embeds every figure it names; return summary.json."""
    summary = json.loads((html_path.parent / "summary.json").read_text())
    parser = _Collector()
    parser.feed(html_path.read_text("utf-8"))
    parser.close()
    assert parser.open_tags == []
    assert parser.external == []
    assert set(parser.figures) == set(summary["figures"])
    for name, sources in parser.figures.items():
        assert len(sources) == 1, name
        prefix = "data:image/png;base64,"
        assert sources[0].startswith(prefix), name
        assert base64.b64decode(sources[0][len(prefix) :])[:8] == PNG_SIGNATURE, name
        assert (html_path.parent / "figures" / name).read_bytes()[:8] == PNG_SIGNATURE
    return summary


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    topology = load_topology()
    positions = {d.id: d.position_m for d in topology.detectors}
    data = topology.model_dump(mode="json")
    root = tmp_path_factory.mktemp("runs")
    ca = queue_table(
        positions, bottleneck_m=63_400.0, onset_min=135.0, front_speed_km_h=12.0, noise=0.05, seed=1
    )
    sumo = queue_table(
        positions, bottleneck_m=63_400.0, onset_min=145.0, front_speed_km_h=9.0, noise=0.05, seed=2
    )
    write_run_dir(root / "ca", ca, source="ca", topology=data)
    write_run_dir(root / "sumo", sumo, source="sumo", topology=data)
    ca.to_csv(root / "observed.csv", index=False)
    return root


def test_report_from_two_runs(runs, tmp_path):
    html_path = report_from_sources(
        [runs / "ca", runs / "sumo"], out_dir=tmp_path / "rep", topology_path=None
    )
    summary = check_report(html_path)
    assert set(summary["figures"]) == {"layout.png", "density.png", "spacetime.png", "fronts.png"}
    table = pd.read_csv(tmp_path / "rep" / "comparison.csv")
    assert set(table.columns) >= REQUIRED_COLUMNS
    assert len(table) == 18
    assert len(summary["claims"]) == len(CLAIMS)
    assert summary["sources"]["ca"]["front"]["front_speed_km_h"] == pytest.approx(12.0, rel=0.1)
    text = html_path.read_text("utf-8")
    for claim in CLAIMS:
        assert claim.text in text
    markdown = (tmp_path / "rep" / "report.md").read_text("utf-8")
    assert "## The paper's claims" in markdown
    assert "(figures/density.png)" in markdown


def test_report_with_an_observed_csv_compares_each_source_with_the_first(runs, tmp_path):
    html_path = report_from_sources(
        [runs / "observed.csv", runs / "ca", runs / "sumo"],
        out_dir=tmp_path / "rep",
        topology_path=None,
    )
    summary = check_report(html_path)
    assert list(summary["comparisons"]) == ["ca vs observed", "sumo vs observed"]
    table = pd.read_csv(tmp_path / "rep" / "comparison.csv")
    assert set(table["compared"]) == {"ca vs observed", "sumo vs observed"}
    # the observed CSV is the CA table itself (written to 6 digits): a perfect match
    ca_rows = table[table["compared"] == "ca vs observed"]
    assert (ca_rows["rmse_density"] < 1e-3).all()
    assert (ca_rows["geh_share_lt5"] == 1).all()


def test_report_command_refuses_mismatched_sources_without_writing(runs, tmp_path, capsys):
    shifted = pd.read_csv(runs / "observed.csv")
    shifted = shifted[shifted["t_start_min"] < 300]
    shifted.to_csv(tmp_path / "short.csv", index=False)
    status = main(
        ["report", str(runs / "ca"), str(tmp_path / "short.csv"), "--out", str(tmp_path / "rep")]
    )
    assert status == 2
    error = capsys.readouterr().err
    assert "intervals do not match" in error
    assert len(error.strip().splitlines()) == 1
    assert not (tmp_path / "rep").exists()


def test_report_refuses_a_missing_source(tmp_path):
    with pytest.raises(OptionError, match="no such file or directory"):
        report_from_sources([tmp_path / "nope"], out_dir=tmp_path / "rep", topology_path=None)
