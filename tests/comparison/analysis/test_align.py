"""Alignment refuses detector tables that do not match, with a message that says why."""

from __future__ import annotations

import pandas as pd
import pytest
from synthetic import queue_table, write_run_dir

from comparison import align, load_source
from comparison.analysis.align import check_table, unique_names
from mchca import InputError, OptionError

POSITIONS = {"D1": 500.0, "D2": 2500.0, "D3": 4500.0}


def _table(**kwargs) -> pd.DataFrame:
    options = {
        "bottleneck_m": 4500.0,
        "onset_min": 30.0,
        "front_speed_km_h": 10.0,
        "duration_min": 60.0,
    }
    options.update(kwargs)
    return check_table(queue_table(POSITIONS, **options), "t")


@pytest.mark.sumo
def test_matching_tables_align():
    aligned = align({"ca": _table(), "sumo": _table(onset_min=40.0)})
    assert aligned.detectors == ("D1", "D2", "D3")
    assert aligned.sources == ("ca", "sumo")
    assert aligned.interval_min == 5.0
    assert aligned.grids["ca"]["speed_km_h"].shape == (3, 12)


def test_refuses_intervals_of_another_length():
    with pytest.raises(OptionError, match=r"intervals do not match: ca has 5-min .* 10-min"):
        align({"ca": _table(), "obs": _table(interval_min=10.0)})


def test_refuses_intervals_over_another_span():
    with pytest.raises(OptionError, match=r"intervals do not match: ca covers 0-60 min"):
        align({"ca": _table(), "obs": _table(duration_min=90.0)})


def test_refuses_shifted_intervals():
    shifted = _table()
    shifted[["t_start_min", "t_end_min"]] += 1.0
    with pytest.raises(OptionError, match="intervals do not match"):
        align({"ca": _table(), "obs": shifted})


def test_refuses_missing_detectors():
    partial = _table()
    partial = partial[partial["detector"] != "D2"]
    with pytest.raises(OptionError, match="detectors do not match: D2 only in ca"):
        align({"ca": _table(), "obs": partial})


def test_refuses_detectors_at_other_positions():
    moved = _table()
    moved.loc[moved["detector"] == "D3", "position_m"] = 4600.0
    with pytest.raises(OptionError, match="D3 sits at 4500 m in ca but at 4600 m in obs"):
        align({"ca": _table(), "obs": moved})


def test_refuses_a_table_whose_detectors_report_different_intervals():
    raw = queue_table(
        POSITIONS, bottleneck_m=4500.0, onset_min=30.0, front_speed_km_h=10.0, duration_min=60.0
    )
    raw = raw.drop(raw.index[(raw["detector"] == "D1") & (raw["t_start_min"] == 55.0)])
    with pytest.raises(OptionError, match="report different intervals"):
        check_table(raw, "obs.csv")


def test_refuses_duplicate_rows_and_text_in_number_columns():
    raw = queue_table(
        POSITIONS, bottleneck_m=4500.0, onset_min=30.0, front_speed_km_h=10.0, duration_min=60.0
    )
    with pytest.raises(OptionError, match="two rows for the interval starting at 0 min"):
        check_table(pd.concat([raw, raw.iloc[:1]]), "obs.csv")
    raw["flow_veh_h"] = raw["flow_veh_h"].astype(object)
    raw.loc[3, "flow_veh_h"] = "lots"
    with pytest.raises(
        OptionError, match=r"obs\.csv: row 4 \(line 5\), column flow_veh_h: 'lots' is not"
    ):
        check_table(raw, "obs.csv")


def test_refuses_columns_in_other_units(tmp_path):
    raw = queue_table(
        POSITIONS, bottleneck_m=4500.0, onset_min=30.0, front_speed_km_h=10.0, duration_min=60.0
    )
    path = tmp_path / "observed.csv"
    raw.assign(speed_m_s=raw["speed_km_h"] / 3.6).drop(columns="speed_km_h").to_csv(path)
    with pytest.raises(OptionError, match=r"observed.csv: column 'speed_m_s' is not in the unit"):
        load_source(path)


def test_refuses_implausible_values_for_the_unit():
    raw = queue_table(
        POSITIONS, bottleneck_m=4500.0, onset_min=30.0, front_speed_km_h=10.0, duration_min=60.0
    )
    raw["density_veh_km_lane"] *= 1000.0  # veh/m read as veh/km, say
    with pytest.raises(
        OptionError, match=r"column density_veh_km_lane: 10000 is over 300, .* other units"
    ):
        check_table(raw, "obs.csv")


def test_loads_run_directories_and_csv_files(tmp_path):
    table = _table()
    write_run_dir(tmp_path / "run", table, source="ca")
    table.to_csv(tmp_path / "observed.csv", index=False)
    run, observed = load_source(tmp_path / "run"), load_source(tmp_path / "observed.csv")
    assert (run.name, run.kind) == ("ca", "ca")
    assert (observed.name, observed.kind) == ("observed", "observed")
    assert run.spacetime is not None
    with pytest.raises(InputError, match="no such file or directory"):
        load_source(tmp_path / "missing.csv")


def test_clashing_names_become_unique(tmp_path):
    table = _table()
    sources = [load_source(write_run_dir(tmp_path / d, table, source="ca")) for d in ("s1", "s2")]
    assert [s.name for s in unique_names(sources)] == ["ca-s1", "ca-s2"]
