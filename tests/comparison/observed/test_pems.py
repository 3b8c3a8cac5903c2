"""PeMS station_5min files (written here in that layout from a synthetic queue) read back
into the detector table they came from, and judged in a report against a topology."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from synthetic import queue_table

from comparison import load_source
from comparison.observed.pems import (
    EFFECTIVE_VEHICLE_LENGTH_M,
    read_pems_stations,
    read_station_map,
)
from mchca import MchcaError, OptionError, load_topology
from mchca.cli.main import main
from mchca.topology.load import packaged_topology_path
from mchca.units import MILE_M

LANES = 3
START = pd.Timestamp("2024-05-03 16:00:00")


def _pems_rows(table: pd.DataFrame, station_of: dict[str, str], length_m: float) -> list[str]:
    """The detector table as PeMS station_5min rows (12 columns + 5 per lane)."""
    rows = []
    for row in table.itertuples():
        when = START + pd.Timedelta(minutes=row.t_start_min)
        count = row.flow_veh_h * (row.t_end_min - row.t_start_min) / 60.0
        occupancy = row.density_veh_km_lane * length_m / 1000.0
        mph = row.speed_km_h * 1000.0 / MILE_M
        lanes = ",".join(
            f"10,{count / LANES:.3f},{occupancy:.6f},{mph:.4f},1" for _ in range(LANES)
        )
        rows.append(
            f"{when:%m/%d/%Y %H:%M:%S},{station_of[row.detector]},7,101,S,ML,0.4,30,100,"
            f"{count:.3f},{occupancy:.6f},{mph:.4f},{lanes}"
        )
    return rows


@pytest.fixture(scope="module")
def observed(tmp_path_factory):
    topology = load_topology()
    positions = {d.id: d.position_m for d in topology.detectors}
    table = queue_table(
        positions, bottleneck_m=63_400.0, onset_min=135.0, front_speed_km_h=12.0, lanes=LANES
    )
    # Real loops never hold a value for hours (a station that does is screened out as
    # stuck): a 1 % wobble in speed and flow, density following.
    wobble = 1.0 + 0.01 * np.sin(np.arange(len(table)))
    table = table.assign(
        speed_km_h=table["speed_km_h"] * wobble, flow_veh_h=table["flow_veh_h"] * wobble**2
    )
    table["density_veh_km_lane"] = table["flow_veh_h"] / (LANES * table["speed_km_h"])
    root = tmp_path_factory.mktemp("pems")
    station_of = {d: str(700_000 + i) for i, d in enumerate(positions)}
    rows = _pems_rows(table, station_of, EFFECTIVE_VEHICLE_LENGTH_M)
    other = table[table["detector"] == "D1"].assign(detector="X")  # a station not mapped
    rows += _pems_rows(other, {"X": "799999"}, EFFECTIVE_VEHICLE_LENGTH_M)
    (root / "d07_text_station_5min_2024_05_03.txt").write_text("\n".join(rows) + "\n")
    pd.DataFrame(
        {
            "station": list(station_of.values()),
            "detector": list(station_of),
            "position_m": list(positions.values()),
        }
    ).to_csv(root / "stations.csv", index=False)
    return root, table


def test_a_pems_file_reads_back_into_the_detector_table(observed):
    root, table = observed
    stations = read_station_map(root / "stations.csv")
    assert stations.effective_length_m == EFFECTIVE_VEHICLE_LENGTH_M
    read = read_pems_stations(root / "d07_text_station_5min_2024_05_03.txt", stations)
    assert set(read["detector"]) == set(table["detector"])  # the unmapped station is left out
    merged = table.merge(read, on=["detector", "t_start_min"], suffixes=("", "_pems"))
    assert len(merged) == len(table)
    for column in ("position_m", "t_end_min", "density_veh_km_lane", "flow_veh_h", "speed_km_h"):
        np.testing.assert_allclose(merged[f"{column}_pems"], merged[column], rtol=1e-4)


def test_density_scales_with_the_effective_vehicle_length(observed):
    root, table = observed
    longer = read_station_map(root / "stations.csv", 2 * EFFECTIVE_VEHICLE_LENGTH_M)
    read = read_pems_stations(root / "d07_text_station_5min_2024_05_03.txt", longer)
    read = read.sort_values(["detector", "t_start_min"], ignore_index=True)
    expected = table.sort_values(["detector", "t_start_min"], ignore_index=True)
    np.testing.assert_allclose(
        read["density_veh_km_lane"], expected["density_veh_km_lane"] / 2, rtol=1e-4
    )


def test_a_missing_speed_is_estimated_from_flow_and_density_when_lanes_are_known(tmp_path):
    table = queue_table(
        {"A": 100.0, "B": 900.0},
        bottleneck_m=900.0,
        onset_min=10.0,
        front_speed_km_h=10.0,
        duration_min=30.0,
        lanes=LANES,
    )
    rows = _pems_rows(table, {"A": "1", "B": "2"}, EFFECTIVE_VEHICLE_LENGTH_M)
    rows = [",".join([*r.split(",")[:11], "", *r.split(",")[12:]]) for r in rows]
    (tmp_path / "s.txt").write_text("\n".join(rows) + "\n")
    (tmp_path / "map.csv").write_text("station,detector,position_m,lanes\n1,A,100,3\n2,B,900,\n")
    read = read_pems_stations(tmp_path / "s.txt", read_station_map(tmp_path / "map.csv"))
    a = read[read["detector"] == "A"].sort_values("t_start_min")
    truth = table[table["detector"] == "A"].sort_values("t_start_min")
    np.testing.assert_allclose(a["speed_km_h"], truth["speed_km_h"], rtol=1e-4)
    assert read.loc[read["detector"] == "B", "speed_km_h"].isna().all()  # no lanes: unknown


@pytest.mark.slow
def test_report_judges_pems_data_against_the_topology_expectations(observed, tmp_path, capsys):
    root, _ = observed
    status = main(
        [
            "report",
            str(root / "d07_text_station_5min_2024_05_03.txt"),
            "--pems-stations",
            str(root / "stations.csv"),
            "--topology",
            str(tmp_path / "missing.toml"),
            "--out",
            str(tmp_path / "bad"),
        ]
    )
    assert status == 2
    assert not (tmp_path / "bad").exists()
    capsys.readouterr()
    status = main(
        [
            "report",
            str(root / "d07_text_station_5min_2024_05_03.txt"),
            "--pems-stations",
            str(root / "stations.csv"),
            "--out",
            str(tmp_path / "rep"),
            "--topology",
            str(packaged_topology_path("mexico_cuernavaca.toml")),
        ]
    )
    assert status == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    verdicts = {
        c["claim"]: c["d07_text_station_5min_2024_05_03_verdict"] for c in summary["claims"]
    }
    assert verdicts["D17 is free before minute 135 and jammed by minute 140"] == "holds"
    assert verdicts["Without the toll booth the road stays in free flow"] == "n/a"
    text = (tmp_path / "rep" / "report.html").read_text("utf-8")
    assert "observed: PeMS station file, 18 stations" in text


@pytest.mark.parametrize(
    ("map_text", "message"),
    [
        ("station,detector\n1,A\n", "missing column(s) position_m"),
        ("station,detector,position_m\n1,A,100\n1,B,200\n", "station 1 appears twice"),
        ("station,detector,position_m\n1,A,-5\n", "row 2: position_m must be a number >= 0"),
    ],
)
def test_a_faulty_station_map_is_named_in_one_line(tmp_path, map_text, message):
    (tmp_path / "map.csv").write_text(map_text)
    with pytest.raises(OptionError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_station_map(tmp_path / "map.csv")


def test_a_station_missing_from_the_file_is_refused(observed, tmp_path):
    root, _ = observed
    (tmp_path / "map.csv").write_text("station,detector,position_m\n700000,D1,500\n123,Z,900\n")
    with pytest.raises(OptionError, match="station\\(s\\) 123 of the station map are not in"):
        load_source(
            root / "d07_text_station_5min_2024_05_03.txt", read_station_map(tmp_path / "map.csv")
        )


def test_a_vehicle_length_without_a_station_map_is_refused(observed, tmp_path, capsys):
    root, _ = observed
    status = main(
        [
            "report",
            str(root / "stations.csv"),
            "--effective-vehicle-length",
            "7",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert status == 2
    assert "--effective-vehicle-length applies only with --pems-stations" in capsys.readouterr().err


# --- PeMS faults -------------------------------------------------------------------------


def _pems_row(minute: int, station: str, lanes: int) -> str:
    when = START + pd.Timedelta(minutes=minute)
    lane = ",".join("10,5,0.05,60,1" for _ in range(lanes))
    return f"{when:%m/%d/%Y %H:%M:%S},{station},7,101,S,ML,0.4,30,100,{5 * lanes},0.05,60,{lane}"


def _pems_pair(tmp_path, *, skip: int | None = None, map_lanes: str = "1,2") -> tuple:
    rows = [
        _pems_row(m, s, n)
        for m in range(0, 60, 5)
        if m != skip
        for s, n in (("400001", 1), ("400002", 2))
    ]
    (tmp_path / "d.txt").write_text("\n".join(rows) + "\n")
    a, b = map_lanes.split(",")
    text = f"station,detector,position_m,lanes\n400001,D1,0,{a}\n400002,D2,800,{b}\n"
    (tmp_path / "map.csv").write_text(text)
    return tmp_path / "d.txt", tmp_path / "map.csv"


def test_stations_with_different_lane_counts_are_read(tmp_path):
    data, station_map = _pems_pair(tmp_path)  # rows of 17 and 22 fields
    source = load_source(data, read_station_map(station_map))
    assert set(source.table["detector"]) == {"D1", "D2"}
    flows = source.table.groupby("detector")["flow_veh_h"].first()
    assert flows["D2"] == pytest.approx(2 * flows["D1"])


@pytest.mark.parametrize("lanes", ["one", "2.5", "0"])
def test_map_lanes_must_be_a_whole_number(tmp_path, lanes):
    _, station_map = _pems_pair(tmp_path, map_lanes=f"1,{lanes}")
    with pytest.raises(MchcaError, match=rf"map\.csv: row 3, column lanes: '{lanes}'"):
        read_station_map(station_map)


def test_map_lanes_that_disagree_with_the_rows_blame_the_map(tmp_path):
    data, station_map = _pems_pair(tmp_path, map_lanes="1,3")
    with pytest.raises(MchcaError, match=r"station 400002 has 2 lane\(s\) here.*map\.csv: row 3"):
        load_source(data, read_station_map(station_map))


def test_a_missing_interval_is_refused(tmp_path):
    data, station_map = _pems_pair(tmp_path, skip=25)
    with pytest.raises(MchcaError, match=r"d\.txt: row \d+, column timestamp: .*gap: 1 missing"):
        load_source(data, read_station_map(station_map))


def test_two_stations_mapped_to_one_position_blame_the_map(tmp_path):
    (tmp_path / "map.csv").write_text("station,detector,position_m\n1,A,100\n2,B,100\n")
    with pytest.raises(MchcaError, match=r"map\.csv: row 3, column position_m: 100 m"):
        read_station_map(tmp_path / "map.csv")


@pytest.mark.parametrize("length", ["inf", "nan", "0.5", "1e6"])
def test_an_implausible_vehicle_length_is_refused(tmp_path, capsys, length):
    data, station_map = _pems_pair(tmp_path)
    status = main(
        [
            *("report", str(data), "--pems-stations", str(station_map)),
            *("--effective-vehicle-length", length, "--out", str(tmp_path / "r")),
        ]
    )
    assert status == 2
    assert "--effective-vehicle-length" in capsys.readouterr().err
