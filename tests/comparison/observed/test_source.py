"""Observed data behind load_source: kinds of file, clock, interval, screening, days, field."""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import pytest

from comparison import load_source
from comparison.observed.source import ObservedOptions
from mchca import MchcaError
from mchca.cli.main import main

if TYPE_CHECKING:
    from pathlib import Path

A9_HEADER = "# Time-series\n# t\tr\tv\tr_1_P\tv_1_P\tr_1_L\tv_1_L\tr_1\tv_1\t...\n"


def a9_file(start_min: int, n: int, *, speed: float | None = None, seed: int = 0) -> str:
    """One lane of loop data at 1 min: density 10-12 veh/km, speed about 90 km/h."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        r = 10.0 + 2.0 * rng.random()
        v = speed if speed is not None else 85.0 + 10.0 * rng.random()
        cells = (start_min + i, r, v, r, v, 0, 0, r, v)
        rows.append("\t".join(f"{c:.4f}" if isinstance(c, float) else str(c) for c in cells))
    return A9_HEADER + "\n".join(rows) + "\n"


def loop_set(folder: Path, files: dict[str, str], positions: list[float] | None = None) -> Path:
    """Loop files and their station table (one lane each, 1 km apart unless given)."""
    folder.mkdir(parents=True, exist_ok=True)
    positions = positions or [1000.0 * i for i in range(len(files))]
    rows = []
    for i, (name, text) in enumerate(files.items()):
        (folder / name).write_text(text)
        rows.append(f"D{i + 1},{positions[i]:g},1,{name}")
    table = folder / "stations.csv"
    table.write_text("detector,position_m,lanes,file\n" + "\n".join(rows) + "\n")
    return table


def three_stations(folder: Path, *, start: int = 300, n: int = 60, stuck: bool = False) -> Path:
    files = {f"s{i}.dat": a9_file(start, n, seed=i) for i in range(3)}
    if stuck:
        files["s1.dat"] = a9_file(start, n, speed=88.0, seed=1)
    return loop_set(folder, files)


# --- readers, clock, interval ------------------------------------------------------------


def test_a_station_table_is_read_on_its_clock_aggregated_and_reconstructed(tmp_path):
    source = load_source(three_stations(tmp_path / "day"))
    assert source.clock_t0_min == 300.0  # 05:00, the first minute of the files
    assert source.table["t_start_min"].min() == 0.0
    assert set(source.table["t_end_min"] - source.table["t_start_min"]) == {5.0}
    assert source.fine is not None
    assert set(source.fine["t_end_min"] - source.fine["t_start_min"]) == {1.0}
    assert len(source.fine) == 5 * len(source.table)
    field = source.spacetime
    assert field is not None
    assert field.bin_m == 100.0
    assert field.t_step_min == 1.0
    assert field.position_m[0] == 0.0
    assert field.position_m[-1] >= 2000.0 - 100.0  # reaches the last station
    # free flow at about 90 km/h and 11 veh/km/lane everywhere between the stations
    assert np.nanmin(field.speed_km_h) > 80.0
    assert 9.0 < np.nanmedian(field.density_veh_km_lane) < 13.0


def test_t0_puts_minute_zero_at_that_clock_time_and_drops_what_comes_before(tmp_path):
    table = three_stations(tmp_path / "day")
    source = load_source(table, observed=ObservedOptions(t0_min=310.0, interval_min=1.0))
    assert source.clock_t0_min == 310.0
    assert source.table["t_start_min"].min() == 0.0
    assert source.table["t_start_min"].max() == 49.0  # 05:10-05:59


def test_a_one_minute_csv_is_aggregated_to_five_minutes_with_its_fine_table_kept(tmp_path):
    fine = load_source(three_stations(tmp_path / "day")).fine
    assert fine is not None
    fine.to_csv(tmp_path / "obs.csv", index=False)
    source = load_source(tmp_path / "obs.csv", observed=ObservedOptions(t0_min=300.0))
    assert source.clock_t0_min == 300.0
    assert set(source.table["t_end_min"] - source.table["t_start_min"]) == {5.0}
    assert source.fine is not None
    assert len(source.fine) == len(fine)
    # flow is conserved by averaging: the 5-min flow is the mean of its five minutes
    first = fine[(fine["detector"] == "D1") & (fine["t_start_min"] < 5)]
    five = source.table[(source.table["detector"] == "D1") & (source.table["t_start_min"] == 0)]
    assert math.isclose(float(five["flow_veh_h"].iloc[0]), float(first["flow_veh_h"].mean()))


def test_several_days_are_one_source_with_their_spread(tmp_path):
    day1 = three_stations(tmp_path / "day1")
    files = {f"s{i}.dat": a9_file(300, 60, seed=10 + i) for i in range(3)}
    day2 = loop_set(tmp_path / "day2", files)
    source = load_source(tmp_path / f"{day1}+{day2}")
    assert source.spread is not None
    assert set(source.spread["days"]) == {2}
    assert (source.spread["speed_std_km_h"] > 0).all()
    assert len(source.spread) == len(source.table)


def test_a_stuck_station_is_left_out_with_its_reason(tmp_path):
    source = load_source(three_stations(tmp_path / "day", stuck=True))
    assert set(source.left_out) == {"D2"}
    assert "speed constant at 88 km/h" in source.left_out["D2"]
    assert "D2" not in set(source.table["detector"])
    assert source.fine is not None
    assert "D2" not in set(source.fine["detector"])


def test_an_interval_other_than_the_runs_is_refused(tmp_path, capsys):
    from synthetic import queue_table, write_run_dir  # noqa: PLC0415 - test helpers

    table = queue_table(
        {"D1": 500.0, "D2": 1500.0}, bottleneck_m=1000.0, onset_min=30.0, front_speed_km_h=12.0
    )
    write_run_dir(tmp_path / "ca", table, source="ca")
    table.to_csv(tmp_path / "obs.csv", index=False)
    status = main(
        [
            *("report", str(tmp_path / "obs.csv"), str(tmp_path / "ca")),
            *("--interval", "10", "--out", str(tmp_path / "r")),
        ]
    )
    assert status == 2
    assert "--interval" in capsys.readouterr().err


# --- the reconstruct command -------------------------------------------------------------


@pytest.mark.slow
def test_reconstruct_writes_the_field_and_its_figure(tmp_path, capsys):
    table = three_stations(tmp_path / "day", stuck=True)
    out = tmp_path / "field"
    status = main(
        [
            *("observed", "reconstruct", str(table)),
            *("--from", "05:10", "--to", "05:40", "--out", str(out)),
        ]
    )
    assert status == 0, capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["spacetime.npz", "spacetime.png"]
    with np.load(out / "spacetime.npz") as grid:
        assert {"position_m", "t_start_min", "density_veh_km_lane", "speed_km_h"} <= set(grid)
        assert grid["speed_km_h"].shape == (30, grid["position_m"].size)
    assert "left out: D2" in capsys.readouterr().out


def test_reconstruct_help_gives_examples(capsys):
    assert main(["observed", "reconstruct", "--help"]) == 0
    assert "mchca observed reconstruct" in capsys.readouterr().out


# --- bad input: one line naming file, row and column, exit 2 -----------------------------


def _csv(tmp_path: Path) -> pd.DataFrame:
    fine = load_source(three_stations(tmp_path / "day")).fine
    assert fine is not None
    return fine.reset_index(drop=True)


def _refused(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    status = main(args)
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.count("\n") == 1
    return err


@pytest.mark.slow
@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (
            lambda t: t.assign(flow_veh_h=t["flow_veh_h"].where(t.index != 7, 1e15)),
            r"row 8 .*column flow_veh_h: 1e\+15 is over",
        ),
        (
            lambda t: t.assign(detector=t["detector"].where(t.index != 4, "")),
            "row 5 .*column detector: an empty cell",
        ),
        (lambda t: t.assign(lane_count=3), "column 'lane_count': not a detector column"),
        (lambda t: t[(t["t_start_min"] != 30)], "column t_start_min: gap"),
        (
            lambda t: pd.concat([t, t.iloc[[3]]], ignore_index=True),
            "row 181 .*column t_start_min: detector D1 has two rows",
        ),
    ],
)
def test_a_faulty_detector_csv_is_refused_in_one_line(tmp_path, capsys, change, expected):
    change(_csv(tmp_path)).to_csv(tmp_path / "obs.csv", index=False)
    err = _refused(["report", str(tmp_path / "obs.csv"), "--out", str(tmp_path / "r")], capsys)
    assert "obs.csv" in err
    assert re.search(expected, err), err


def test_a_station_file_missing_from_the_table_is_named(tmp_path, capsys):
    table = three_stations(tmp_path / "day")
    (tmp_path / "day" / "s2.dat").unlink()
    err = _refused(["observed", "reconstruct", str(table), "--out", str(tmp_path / "r")], capsys)
    assert "stations.csv: row 4, column 'file': station file" in err


def test_positions_that_do_not_increase_are_named(tmp_path, capsys):
    files = {f"s{i}.dat": a9_file(300, 20, seed=i) for i in range(3)}
    table = loop_set(tmp_path / "day", files, positions=[0.0, 2000.0, 1500.0])
    err = _refused(["observed", "reconstruct", str(table), "--out", str(tmp_path / "r")], capsys)
    assert "row 4, column 'position_m': position 1500 m does not increase" in err


def test_unsorted_times_in_a_loop_file_are_named(tmp_path, capsys):
    table = three_stations(tmp_path / "day")
    lines = (tmp_path / "day" / "s0.dat").read_text().splitlines(keepends=True)
    lines[5], lines[6] = lines[6], lines[5]
    (tmp_path / "day" / "s0.dat").write_text("".join(lines))
    err = _refused(["observed", "reconstruct", str(table), "--out", str(tmp_path / "r")], capsys)
    assert "s0.dat: row 7, column 't': time" in err
    assert "unsorted" in err


def test_an_unknown_station_table_column_is_refused(tmp_path):
    table = three_stations(tmp_path / "day")
    text = table.read_text().splitlines()
    table.write_text("\n".join([text[0] + ",comment"] + [t + ",x" for t in text[1:]]) + "\n")
    with pytest.raises(MchcaError, match="row 1, column 'comment': not a station table column"):
        load_source(table)


# --- real roads --------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "first_clock"), [("A9South_1998_10_29", 300.0), ("A5S_2001_06_11", 60.0)]
)
def test_real_sets_load_from_their_raw_files_with_a_field(observed_root, name, first_clock):
    source = load_source(observed_root / name / "stations.csv")
    assert source.name == name
    assert source.clock_t0_min == first_clock  # the files' first minute
    assert source.fine is not None
    assert source.spacetime is not None
    stations = pd.read_csv(observed_root / name / "stations.csv")
    kept = set(source.table["detector"])
    assert kept | set(source.left_out) == set(stations["detector"])
    assert len(kept) >= len(stations) - 2
    field = source.spacetime
    assert field.position_m[-1] >= stations["position_m"].max() - 100.0
    assert np.isfinite(field.speed_km_h).mean() > 0.99


@pytest.mark.slow
def test_a9_morning_queue_is_in_its_reconstruction(observed_root):
    source = load_source(observed_root / "A9South_1998_10_29" / "stations.csv")
    field = source.spacetime
    assert field is not None
    assert source.clock_t0_min is not None
    km = 495.04 + field.position_m / 1000.0
    clock = source.clock_t0_min + field.t_start_min
    rows = (clock >= 7 * 60) & (clock < 9 * 60)
    cols = (km >= 520.0) & (km <= 524.0)
    queue = field.speed_km_h[np.ix_(rows, cols)]
    assert np.nanmedian(queue) < 40.0
    before = field.speed_km_h[np.ix_(clock < 6 * 60, cols)]
    assert np.nanmedian(before) > 80.0  # free before the queue forms (about 06:35)
