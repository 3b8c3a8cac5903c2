"""Sweeps on a real local Dask cluster running the real CA: a toll that binds harder queues more."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pandas as pd
import pytest

from comparison.batch.sweep import combination_name, combinations, parse_vary
from mchca.cli.main import main

if TYPE_CHECKING:
    from pathlib import Path

TIGHT, LOOSE = 500.0, 2000.0
"""Toll capacities (veh/h) of the 3 km test road, whose inflow rises to 1600 veh/h."""


@pytest.mark.dask
def test_a_tighter_toll_makes_a_longer_and_longer_lasting_queue(
    small_toll_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "sweep"
    status = main(
        [
            "sweep",
            "--vary",
            f"toll.capacity_veh_h={TIGHT:g},{LOOSE:g}",
            "--seeds",
            "1-2",
            "--topology",
            str(small_toll_file),
            "--workers",
            "2",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert status == 0
    table = pd.read_csv(out / "sweep.csv")
    assert len(table) == 4  # 2 capacities x 2 seeds, CA only
    assert set(table["toll.capacity_veh_h"]) == {TIGHT, LOOSE}
    assert {"total_delay_veh_h", "longest_queue_km", "jam_duration_min"} <= set(table.columns)
    assert {"onset_min_A", "onset_min_B"} <= set(table.columns)
    by_capacity = table.groupby("toll.capacity_veh_h")
    queue = by_capacity["longest_queue_km"].min(), by_capacity["longest_queue_km"].max()
    # Every tight-toll run queues further than every loose-toll run.
    assert queue[0][TIGHT] > queue[1][LOOSE]
    duration = by_capacity["jam_duration_min"]
    assert duration.min()[TIGHT] > duration.max()[LOOSE]
    for capacity in (TIGHT, LOOSE):
        run_dir = out / "runs" / f"toll.capacity_veh_h={capacity:g}" / "ca-seed0001"
        meta = json.loads((run_dir / "run.json").read_text())
        assert meta["toll_capacity_veh_h"] == capacity
    report = (out / "report.html").read_text()
    assert "data:image/png;base64," in report
    assert "toll.capacity_veh_h" in report


def test_vary_parsing_and_every_combination() -> None:
    assert parse_vary("model.R=0.1, 0.2") == ("model.R", ["0.1", "0.2"])
    grid = combinations({"a": ["1", "2"], "b": ["x", "y", "z"]})
    assert len(grid) == 6
    assert grid[0] == {"a": "1", "b": "x"}
    assert len({combination_name(c) for c in grid}) == 6
    for bad in ("model.R", "=1,2", "model.R=", "model.R=1,1"):
        with pytest.raises(Exception, match="vary"):
            parse_vary(bad)


@pytest.mark.dask
def test_a_bad_vary_ends_with_one_line_and_no_output(
    small_toll_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bad"
    args = ["sweep", "--topology", str(small_toll_file), "--out", str(out), "--quiet"]
    assert main([*args, "--vary", "toll.nothing=1,2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "toll.nothing" in err
    assert "\n" not in err
    assert main([*args, "--vary", "model.R=0.1", "--set", "model.R=0.2"]) == 2
    assert "model.R is both varied and set" in capsys.readouterr().err
    assert not out.exists()
