"""``mchca pair``: its shorter warm-up reaches a steady state, and a small real pair run
produces a complete report."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from report_checks import REQUIRED_COLUMNS, check_report

from comparison import pair_topology, run_pair
from mchca import load_topology
from mchca.ca.study import run_study
from mchca.cli.main import main
from mchca.topology.load import packaged_topology_path

EXAMPLE = packaged_topology_path("example_toll.toml")
SHORT_EXAMPLE = {
    "demand.warmup": "600",
    "demand.periods.0.duration_min": "10",
    "demand.periods.1.duration_min": "15",
    "demand.periods.2.duration_min": "10",
}


def test_pair_warmup_replaces_10_l_unless_the_user_sets_one():
    topology, note = pair_topology(None, {}, None)
    # two crossings of 64 km at 81 km/h: 5689 s, rounded up to 95 min
    assert topology.warmup_steps == topology.short_warmup_steps == 5700
    assert "instead of the paper's 10 L" in note["warmup_note"]
    topology, note = pair_topology(None, {"demand.warmup": "20000"}, None)
    assert topology.warmup_steps == 20000
    assert "warmup_note" not in note
    topology, _ = pair_topology(EXAMPLE, {}, None)
    assert topology.warmup_steps == load_topology(EXAMPLE).warmup_steps  # a number: kept


@pytest.mark.slow
def test_pair_warmup_brings_the_ca_to_a_steady_state():
    """After the pair's warm-up the whole road already carries the first period's flow.

    Every detector, from the entrance to the toll, carries the inflow plus the net share of
    the ramps upstream of it in the first 15 minutes already, and over the first hour.
    A road still filling would show low or no flow at the far detectors at first.
    """
    topology, _ = pair_topology(
        None, {"demand.periods": "[{duration_min = 60.0, inflow_veh_h = 2000.0}]"}, None
    )
    table = run_study(topology, seed=3, progress=False, options={}).detectors

    def expected(position_m: float) -> float:
        on = sum(r.share for r in topology.on_ramps if r.position_m < position_m)
        off = sum(r.share for r in topology.off_ramps if r.position_m < position_m)
        return 2000.0 * (1 + on - off)

    for detector, rows in table.groupby("detector"):
        local = expected(float(rows["position_m"].iloc[0]))
        first = rows[rows["t_start_min"] < 15]
        # platoons make 5-min flows vary by tens of percent; a 15-min mean much less
        assert first["flow_veh_h"].mean() > 0.6 * local, detector
        assert (first["density_veh_km_lane"] > 0).all(), detector
        assert rows["flow_veh_h"].mean() == pytest.approx(local, rel=0.1), detector


@pytest.fixture(scope="module")
def pair_dir(tmp_path_factory):
    pytest.importorskip("sumo_net")
    out = tmp_path_factory.mktemp("pair") / "out"
    report = run_pair(
        topology_path=EXAMPLE,
        overrides=SHORT_EXAMPLE,
        out_dir=out,
        seed=2,
        car_following="krauss",
        variant=None,
        progress=False,
    )
    assert report == out / "report.html"
    return out


@pytest.mark.sumo
def test_small_pair_run_writes_a_complete_report(pair_dir):
    for name in (
        "ca/detectors.csv",
        "ca/run.json",
        "sumo/detectors.csv",
        "sumo/run.json",
        "comparison.csv",
        "summary.json",
        "report.html",
        "report.md",
    ):
        assert (pair_dir / name).is_file(), name
    summary = check_report(pair_dir / "report.html")
    assert summary["figures"] == ["layout.png", "density.png", "spacetime.png", "fronts.png"]
    assert list(summary["comparisons"]) == ["sumo vs ca"]
    assert summary["pair"]["seed"] == 2
    assert summary["sources"]["ca"]["path"] == str(pair_dir / "ca")  # not the staging path
    table = pd.read_csv(pair_dir / "comparison.csv")
    assert set(table.columns) >= REQUIRED_COLUMNS
    assert list(table["detector"]) == ["D1", "D2", "D3", "D4"]


@pytest.mark.sumo
def test_both_models_ran_the_same_topology_and_schedule(pair_dir):
    ca = json.loads((pair_dir / "ca" / "run.json").read_text())
    sumo = json.loads((pair_dir / "sumo" / "run.json").read_text())
    assert ca["topology_sha256"] == sumo["topology_sha256"]
    assert ca["topology"]["demand"]["warmup"] == 600
    assert ca["options"]["pair_warmup_steps"] == sumo["options"]["pair_warmup_steps"] == 600
    assert ca["seed"] == sumo["seed"] == 2
    ca_table = pd.read_csv(pair_dir / "ca" / "detectors.csv")
    sumo_table = pd.read_csv(pair_dir / "sumo" / "detectors.csv")
    assert ca_table["t_end_min"].max() == sumo_table["t_end_min"].max() == 35.0


@pytest.mark.sumo
def test_pair_refuses_an_unknown_variant(tmp_path, capsys):
    status = main(["pair", "--variant", "tunnel", "--out", str(tmp_path / "p"), "--quiet"])
    assert status == 2
    assert "known ones: no_toll, extra_lane" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()
