"""The capacity-matched SUMO twin (sumo_net.run.calibrate) and the report's Capacities section.

Real SUMO and the real CA on tests/data/lane_drop.toml (6 km, 3 -> 2 lanes at km 4): the
pair with ``match="capacity"`` and with ``match="none"``, each run once per module, sharing
one cache directory.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
import pytest
from roads import DATA, SMALL_TOLL_TOML

from mchca import load_topology
from mchca.cli.main import main

if TYPE_CHECKING:
    from collections.abc import Iterator

pytest.importorskip("sumo_net")

from sumo_net.net.demand import LITERAL_TWIN
from sumo_net.run.calibrate import STEP_S, capacity_match

LANE_DROP = DATA / "lane_drop.toml"
ISSUE_COLUMNS = "bottleneck,kind,position_m,lanes_before,lanes_after,model,discharge_veh_h,discharge_veh_h_lane,stderr_veh_h"
UPSTREAM_DETECTOR = "D4"
DROP_M = 4000.0
"""Where the fixture's three lanes narrow to two (m)."""
"""The lane-drop road's detector just upstream of the drop."""

PLAIN_TOML = """
[road]
length_m = 1500.0

[[sections]]
start_m = 0.0
end_m = 1500.0
lanes = 1

[demand]
warmup = 0

[[demand.periods]]
duration_min = 5.0
inflow_veh_h = 600.0
"""


@pytest.fixture(scope="module")
def cache_home(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    home = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("XDG_CACHE_HOME", str(home))
        yield home


def _pair(root: Path, match: str, cache_home: Path) -> Path:
    out = root / match
    assert cache_home.is_dir()
    command = ["pair", "--topology", str(LANE_DROP), "--match", match, "--out", str(out)]
    assert main([*command, "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def matched(cache_home: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _pair(tmp_path_factory.mktemp("pairs"), "capacity", cache_home)


@pytest.fixture(scope="module")
def literal(cache_home: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _pair(tmp_path_factory.mktemp("pairs"), "none", cache_home)


def _run(out: Path, source: str = "sumo") -> dict[str, Any]:
    data: dict[str, Any] = json.loads((out / source / "run.json").read_text("utf-8"))
    return data


@pytest.mark.sumo
def test_matched_discharge_at_the_drop_agrees_within_5_percent(matched: Path) -> None:
    run = _run(matched)
    record = run["calibration"]
    assert record["match"] == "capacity"
    (drop,) = record["bottlenecks"]
    assert drop["kind"] == "lane_drop"
    assert drop["position_m"] == 4000.0
    assert abs(drop["achieved_veh_h"] / drop["target_veh_h"] - 1) <= 0.05
    assert drop["collisions"] == drop["teleports"] == 0
    assert all(t["collisions"] == t["teleports"] == 0 for t in record["search"])
    assert len(record["search"]) >= 2
    assert record["sumo_runs"] == len(record["search"]) + 1  # + the literal twin's run
    assert drop["literal_veh_h"] < 0.95 * drop["target_veh_h"]  # the gap it closed
    assert record["wall_s"] > 0
    # The run itself used the calibrated parameters, and stayed safe.
    assert run["step_length_s"] == STEP_S
    assert run["vehicle_types"]["fast"]["tau"] == record["tuning"]["tau_s"]
    assert run["collisions"] == run["teleports"] == 0


@pytest.mark.sumo
def test_matched_jam_onset_upstream_of_the_drop_within_10_min(matched: Path) -> None:
    # The queue's onset upstream of the drop: the first jammed interval of the detectors
    # before it. (Matched SUMO's D4, 300 m before the drop, runs stop-and-go: its 5-min speed
    # alternates around 40 km/h, so by the speed rule it never jams two intervals running,
    # while the queue it feeds is jammed at D3 from the next interval on.)
    table = pd.read_csv(matched / "comparison.csv")
    upstream = table[table["position_m"] < DROP_M]
    assert UPSTREAM_DETECTOR in set(upstream["detector"])
    ca, sumo = upstream["onset_ca_min"].min(), upstream["onset_sumo_min"].min()
    assert math.isfinite(ca)
    assert math.isfinite(sumo)
    assert abs(sumo - ca) <= 10.0
    section = (matched / "report.md").read_text("utf-8").split("## Capacities")[1]
    assert "sumo, unmatched" in section  # before and after matching, side by side
    assert "not explained by a capacity difference" in section


@pytest.mark.sumo
def test_unmatched_report_shows_the_capacity_gap(literal: Path) -> None:
    run = _run(literal)
    record = run["calibration"]
    assert record["match"] == "none"
    assert run["step_length_s"] == 1.0
    (drop,) = record["bottlenecks"]
    gap = drop["achieved_veh_h"] / drop["target_veh_h"] - 1
    assert gap < -0.05  # the literal twin discharges clearly less than the CA
    shown = f"{100 * drop['gap']:+.1f} %"
    for name in ("report.html", "report.md"):
        text = (literal / name).read_text("utf-8")
        assert "Capacities" in text
        assert shown in text, name
    assert (literal / "figures" / "capacity_fd.png").stat().st_size > 0
    # SUMO jams earlier upstream of the drop, and the section says why.
    assert "a capacity difference that explains the onset difference" in text


@pytest.mark.sumo
def test_second_match_comes_from_the_cache(matched: Path) -> None:
    run = _run(matched)
    again = capacity_match(load_topology(LANE_DROP), "capacity")
    assert again.record["cache"] == "hit"
    assert again.tuning.tau_s == run["calibration"]["tuning"]["tau_s"]
    assert again.record["cache_key"] == run["calibration"]["cache_key"]


@pytest.mark.sumo
def test_corrupt_or_unwritable_cache_costs_only_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "plain.toml"
    path.write_text(PLAIN_TOML, "utf-8")
    topology = load_topology(path)  # no lane drop or merge: nothing to run
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    first = capacity_match(topology, "capacity", with_fd=False)
    assert first.record["cache"] == "miss"
    cache_file = Path(first.record["cache_file"])
    assert cache_file.is_file()
    assert capacity_match(topology, "capacity", with_fd=False).record["cache"] == "hit"
    cache_file.write_text("{not json", "utf-8")
    corrupt = capacity_match(topology, "capacity", with_fd=False)
    assert corrupt.record["cache"] == "miss"
    assert corrupt.tuning == first.tuning
    assert json.loads(cache_file.read_text("utf-8"))["cache_key"] == first.record["cache_key"]
    blocker = tmp_path / "a-file"
    blocker.write_text("", "utf-8")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    unwritable = capacity_match(topology, "capacity", with_fd=False)
    assert unwritable.record["cache"].startswith("unwritable")
    assert unwritable.tuning == first.tuning


@pytest.mark.sumo
@pytest.mark.usefixtures("matched", "literal")  # their match records are in the cache
def test_capacity_cli_writes_the_tables(tmp_path: Path) -> None:
    out = tmp_path / "cap"
    assert main(["capacity", "--topology", str(LANE_DROP), "--out", str(out)]) == 0
    table = pd.read_csv(out / "capacity.csv")
    assert list(table.columns[:9]) == ISSUE_COLUMNS.split(",")
    assert set(table["model"]) == {"ca", "sumo", "sumo_matched"}
    rows = table.set_index("model")
    assert rows.loc["ca", "discharge_veh_h_lane"] == pytest.approx(
        rows.loc["ca", "discharge_veh_h"] / 2
    )
    fd = pd.read_csv(out / "fd.csv")
    assert list(fd.columns[:4]) == ["model", "density_veh_km_lane", "flow_veh_h_lane", "speed_km_h"]
    assert set(fd["model"]) == {"ca", "sumo", "sumo_matched"}
    # flow = density x speed at every point
    assert (fd["flow_veh_h_lane"] - fd["density_veh_km_lane"] * fd["speed_km_h"]).abs().max() < 1
    assert (out / "fd.png").stat().st_size > 0


@pytest.mark.sumo
def test_capacity_cli_bad_topology_fails_cleanly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cap"
    assert main(["capacity", "--topology", str(tmp_path / "missing.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "missing.toml" in err
    assert not out.exists()


@pytest.mark.sumo
def test_toll_gate_keeps_its_capacity_at_the_matched_step(tmp_path: Path) -> None:
    from sumo_net import TwinTuning, run_sumo_study  # noqa: PLC0415

    saturating = "duration_min = 30.0\ninflow_veh_h = 2400.0"  # above the toll's 1500 veh/h
    text = SMALL_TOLL_TOML.replace("duration_min = 10.0\ninflow_veh_h = 1600.0", saturating)
    text = text.replace(
        "duration_min = 10.0\ninflow_veh_h = 900.0", "duration_min = 2.0\ninflow_veh_h = 900.0"
    )
    assert saturating in text
    path = tmp_path / "toll.toml"
    path.write_text(text, "utf-8")
    topology = load_topology(path)
    run_sumo_study(topology, tmp_path / "run", tuning=TwinTuning(step_length_s=STEP_S, tau_s=0.6))
    run = json.loads((tmp_path / "run" / "run.json").read_text("utf-8"))
    assert run["step_length_s"] == STEP_S
    assert run["toll"]["saturated_windows"] >= 3
    assert run["toll_outflow_veh_h"] == pytest.approx(1500.0, rel=0.05)
    assert run["toll"]["max_window_outflow_veh_h"] == pytest.approx(1500.0, rel=0.001)
    assert run["collisions"] == run["teleports"] == 0


@pytest.mark.parametrize("command", ["sumo", "pair"])
def test_match_option_refuses_an_unknown_mode(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main([command, "--match", "exact", "--out", str(out)]) == 2
    assert "--match" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.sumo
def test_a_drop_the_demand_never_reaches_is_not_matched(cache_home: Path) -> None:
    # Peak 4000 veh/h: below both models' discharge at the drop (about 4230 and 5900).
    below = {"demand.periods.1.inflow_veh_h": "3500", "demand.periods.2.inflow_veh_h": "4000"}
    topology = load_topology(LANE_DROP, below)
    assert cache_home.is_dir()
    result = capacity_match(topology, "capacity", with_fd=False)
    assert result.tuning == LITERAL_TWIN
    assert "not matched" in result.record["note"]
    (drop,) = result.record["bottlenecks"]
    assert drop["achieved_veh_h"] < 0.95 * drop["target_veh_h"]  # the gap is still shown
    assert 0.95 * min(drop["achieved_veh_h"], drop["target_veh_h"]) > 4000
