"""The report: self-contained HTML that parses and embeds every figure it names, a Markdown
summary, comparison.csv and summary.json; built from finished runs and observed CSVs."""

from __future__ import annotations

import html
import os

import pandas as pd
import pytest
from report_checks import REQUIRED_COLUMNS, check_report
from roads import CLOSURE, closure_road
from synthetic import lwr_queue_table, queue_table, write_run_dir

from comparison import analyse, report_from_sources
from comparison.analysis.align import Source, check_table
from comparison.report.pair import build_sections, shockwave_table
from mchca import InputError, load_topology, topology_from_dict
from mchca.cli.main import main
from mchca.topology.load import packaged_topology_path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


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


@pytest.mark.sumo
def test_report_from_two_runs(runs, tmp_path):
    html_path = report_from_sources(
        [runs / "ca", runs / "sumo"], out_dir=tmp_path / "rep", topology_path=None
    )
    summary = check_report(html_path)
    assert set(summary["figures"]) == {"layout.png", "density.png", "spacetime.png", "fronts.png"}
    table = pd.read_csv(tmp_path / "rep" / "comparison.csv")
    assert set(table.columns) >= REQUIRED_COLUMNS
    assert len(table) == 18
    expectations = load_topology().expectations
    assert [c["claim"] for c in summary["claims"]] == [e.statement() for e in expectations]
    assert summary["sources"]["ca"]["front"]["front_speed_km_h"] == pytest.approx(12.0, rel=0.1)
    text = html_path.read_text("utf-8")
    for entry in expectations:
        assert html.escape(entry.statement()) in text
    assert "cellular automaton run" in text
    assert "SUMO run" in text
    markdown = (tmp_path / "rep" / "report.md").read_text("utf-8")
    assert "## Expectations" in markdown
    assert "(figures/density.png)" in markdown
    assert "2e+03" not in text  # positions in km with fixed decimals, never e-notation
    assert '<td class="num">63.40</td>' in text  # D17


@pytest.mark.sumo
def test_report_with_an_observed_csv_compares_each_source_with_the_first(runs, tmp_path):
    html_path = report_from_sources(
        [runs / "observed.csv", runs / "ca", runs / "sumo"],
        out_dir=tmp_path / "rep",
        topology_path=None,
    )
    summary = check_report(html_path)
    assert summary["sources"]["observed"]["variant"] is None
    assert "observed detector data (CSV)" in html_path.read_text("utf-8")
    assert list(summary["comparisons"]) == ["ca vs observed", "sumo vs observed"]
    table = pd.read_csv(tmp_path / "rep" / "comparison.csv")
    assert set(table["compared"]) == {"ca vs observed", "sumo vs observed"}
    # the observed CSV is the CA table itself (written to 6 digits): a perfect match
    ca_rows = table[table["compared"] == "ca vs observed"]
    assert (ca_rows["rmse_density"] < 1e-3).all()
    assert (ca_rows["geh_share_lt5"] == 1).all()


@pytest.mark.sumo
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
    with pytest.raises(InputError, match="no such file or directory"):
        report_from_sources([tmp_path / "nope"], out_dir=tmp_path / "rep", topology_path=None)


def _no_toll_lane_drop() -> dict:
    """A 30 km three-lane motorway narrowing to two, no toll, no expectations."""
    return {
        "road": {"name": "lane drop", "length_m": 30_000.0},
        "sections": [
            {"start_m": 0.0, "end_m": 20_000.0, "lanes": 3},
            {"start_m": 20_000.0, "end_m": 30_000.0, "lanes": 2},
        ],
        "detectors": [{"id": f"D{i + 1}", "position_m": 1000.0 + 2500.0 * i} for i in range(11)],
        "demand": {"warmup": 600, "periods": [{"duration_min": 120.0, "inflow_veh_h": 4500.0}]},
    }


@pytest.mark.slow
@pytest.mark.parametrize("road", ["example", "lane_drop"])
def test_a_road_without_expectations_gets_no_mch_claim_and_no_variant_verdict(road, tmp_path):
    if road == "example":
        topology = load_topology(packaged_topology_path("example_toll.toml"))
    else:
        topology = topology_from_dict(_no_toll_lane_drop())
    positions = {d.id: d.position_m for d in topology.detectors}
    last = max(positions.values())
    table = queue_table(
        positions, bottleneck_m=last, onset_min=30.0, front_speed_km_h=10.0, duration_min=80.0
    )
    write_run_dir(tmp_path / "ca", table, source="ca", topology=topology.model_dump(mode="json"))
    html_path = report_from_sources([tmp_path / "ca"], out_dir=tmp_path / "rep", topology_path=None)
    summary = check_report(html_path)
    assert summary["claims"] == []
    assert summary["sources"]["ca"]["variant"] is None
    text = html_path.read_text("utf-8")
    assert "The topology states no expectations, so nothing is judged." in text
    for entry in load_topology().expectations:
        assert html.escape(entry.statement()) not in text
    for word in ("no_toll", "extra_lane", 'class="holds"', 'class="fails"', "Table 1"):
        assert word not in text
    assert "as given" in text


@pytest.mark.sumo
def test_the_report_page_loads_nothing_and_fits_a_1280_px_window(runs, tmp_path):
    screenshot = pytest.importorskip("benchmarks.report_screenshot")
    if screenshot.chromium() is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is not installed, and CI must check the report in a browser")
        pytest.skip("chromium is not installed")
    html_path = report_from_sources(
        [runs / "observed.csv", runs / "ca", runs / "sumo"],
        out_dir=tmp_path / "rep",
        topology_path=None,
    )
    result = screenshot.check_report(html_path, tmp_path / "shot", 1280)
    assert result["external_requests"] == []
    assert result["page_px"] <= 1280
    assert result["narrow_figures"] == []
    assert (tmp_path / "shot" / "report.png").read_bytes()[:8] == PNG_SIGNATURE


SHOCK_POSITIONS = {f"D{i:02d}": 250.0 * i for i in range(1, 20)}


def _lwr_source(name: str, onset_min: float, topology=None) -> Source:
    """A queue whose tail and recovery obey shock-wave theory exactly (2 lanes)."""
    table = lwr_queue_table(
        SHOCK_POSITIONS,
        bottleneck_m=4500.0,
        onset_min=onset_min,
        end_min=40.0,
        arriving=(1500.0, 20.0),
        queued=(1000.0, 70.0),
        discharge=(1800.0, 28.0),
    )
    return Source(name, check_table(table, name), topology=topology)


@pytest.mark.sumo
def test_the_report_sets_each_queue_front_beside_its_shock_wave_prediction():
    analysis = analyse([_lwr_source("ca", 10.0), _lwr_source("sumo", 12.0)])
    table = shockwave_table(analysis)
    assert table is not None
    rows = [dict(zip(table.header, row, strict=True)) for row in table.rows]
    waves = ("queue tail", "queue tail, settled queue", "recovery")
    assert [(r["source"], r["wave"]) for r in rows] == [
        (s, w) for s in ("ca", "sumo") for w in waves
    ]
    # theory: tail (1500 - 1000) / (70 - 20) = 10 km/h, recovery (1800 - 1000) / (70 - 28)
    tail, recovery = 10.0, 800.0 / 42.0
    for row in rows:
        predicted = float(str(row["predicted (km/h)"]).split(" ± ")[0])
        assert predicted == pytest.approx(recovery if row["wave"] == "recovery" else tail, rel=0.1)
        assert row["verdict"] == "agree within errors"
    section = next(s for s in build_sections(analysis) if s.title == "Shock waves")
    assert section.lines == ("Every front with enough data agrees with its shock-wave prediction.",)


@pytest.mark.slow
def test_a_source_without_queues_has_no_shock_wave_section():
    free = queue_table(SHOCK_POSITIONS, bottleneck_m=0.0, onset_min=1e9, front_speed_km_h=12.0)
    analysis = analyse([Source("ca", check_table(free, "ca"))])
    assert shockwave_table(analysis) is None
    assert "Shock waves" not in [s.title for s in build_sections(analysis)]


@pytest.mark.slow
def test_the_space_time_figure_boxes_the_roads_events():
    crash = {**CLOSURE, "name": "crash"}
    with_event = analyse([_lwr_source("ca", 10.0, closure_road([crash]))])
    without = analyse([_lwr_source("ca", 10.0, closure_road([]))])
    boxed = next(s for s in build_sections(with_event) if s.title == "Speed in space and time")
    plain = next(s for s in build_sections(without) if s.title == "Speed in space and time")
    assert "Dashed boxes: the road's events" in boxed.figures[0].caption
    assert "Dashed boxes" not in plain.figures[0].caption
    assert boxed.figures[0].png != plain.figures[0].png
