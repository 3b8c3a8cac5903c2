"""Whole studies: schedule, detectors table, metadata, reproducibility, output files."""

import hashlib
import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from roads import SMALL_TOLL_TOML

from mchca import DETECTOR_COLUMNS, OptionError, read_run, run_study, topology_from_dict
from mchca.record.detectors import read_detectors_csv
from mchca.topology.load import load_topology, packaged_topology_path


def small_topology(**changes):
    data = tomllib.loads(SMALL_TOLL_TOML)
    for key, value in changes.items():
        section, field = key.split("__")
        data.setdefault(section, {})[field] = value
    return topology_from_dict(data)


@pytest.fixture(scope="module")
def result():
    return run_study(small_topology(), seed=5)


def test_detector_table_covers_the_schedule_after_the_warmup(result):
    table = result.detectors
    assert tuple(table.columns) == DETECTOR_COLUMNS
    assert set(table["detector"]) == {"A", "B"}
    starts = sorted(set(table["t_start_min"]))
    assert starts == [0.0, 5.0, 10.0, 15.0]  # 20 min in 5-min intervals; warm-up left out
    assert (table["t_end_min"] - table["t_start_min"] == 5.0).all()
    assert (table["density_veh_km_lane"] >= 0).all()
    assert (table["speed_km_h"].dropna() <= 135.0).all()


def test_counters_balance_and_are_recorded(result):
    meta = result.metadata
    assert meta["inserted"] == meta["exited"] + meta["present_at_end"]
    assert meta["dropped"] == 0
    assert meta["sim_seconds"] == 500 + 20 * 60
    assert meta["vehicle_updates"] > 0
    assert meta["seed"] == 5
    assert meta["topology_sha256"] == small_topology().sha256()
    for key in ("numpy", "numba", "mchca", "eclipse-sumo"):
        assert key in meta["versions"]
    assert meta["model"]["update"] == "ordered"


def test_detector_flow_near_the_entrance_is_the_inflow():
    topo = small_topology(demand__warmup=300)
    res = run_study(topo, seed=8)
    a = res.detectors[res.detectors["detector"] == "A"]
    counted = (a["flow_veh_h"] * 5 / 60).sum()  # vehicles that crossed A in 20 min
    expected = (900 * 10 + 1600 * 10) / 60
    # Bernoulli arrivals: sd sqrt(n q (1 - q)) per lane; plus the few vehicles between 0 and A
    sd = np.sqrt(2 * 1200 * 0.25 * 0.75)
    assert abs(counted - expected) < 4.5 * sd + 20


def test_same_seed_same_output_other_seed_differs():
    topo = small_topology()
    a = run_study(topo, seed=3)
    b = run_study(topo, seed=3)
    c = run_study(topo, seed=4)
    pd.testing.assert_frame_equal(a.detectors, b.detectors)
    assert np.array_equal(a.spacetime.speed_km_h, b.spacetime.speed_km_h, equal_nan=True)
    assert a.metadata["inserted"] == b.metadata["inserted"]
    assert not a.detectors["flow_veh_h"].equals(c.detectors["flow_veh_h"])


def test_spacetime_grid_is_consistent_with_the_road(result):
    st = result.spacetime
    assert st.position_m[0] == 0.0
    assert st.position_m.size == 30  # 3 km in 100 m bins
    assert st.t_start_min.size == 20  # 1-min frames
    assert st.density_veh_km_lane.shape == (20, 30)
    assert st.lane_density_veh_km.shape == (2, 20, 30)
    # lane 1 does not exist in the one-lane stretch (1500-2700 m)
    assert np.isnan(st.lane_density_veh_km[1, :, 16:26]).all()
    assert np.nanmax(st.speed_km_h) <= 135.0


def test_written_record_holds_all_files_and_reads_back_equal(tmp_path: Path, result):
    out = result.write(tmp_path / "run")
    assert sorted(p.name for p in out.iterdir()) == [
        "detectors.csv",
        "run.json",
        "spacetime.npz",
        "travel_times.csv",
    ]
    table = read_detectors_csv(out / "detectors.csv")
    assert len(table) == len(result.detectors)
    meta = json.loads((out / "run.json").read_text())
    assert meta["source"] == "ca"
    with np.load(out / "spacetime.npz") as npz:
        assert set(npz.files) >= {"position_m", "t_start_min", "density_veh_km_lane", "speed_km_h"}
    assert not list(tmp_path.glob(".run.partial-*"))
    back = read_run(out)
    pd.testing.assert_frame_equal(back.detectors, read_detectors_csv(out / "detectors.csv"))
    assert back.spacetime is not None
    assert np.array_equal(back.spacetime.speed_km_h, result.spacetime.speed_km_h, equal_nan=True)
    assert back.spacetime.lane_density_veh_km is not None
    assert back.metadata.inserted == result.metadata.inserted
    assert back.metadata["model"] == result.metadata["model"]


def _digests(record):
    """SHA-256 of the detector table as written and of every space-time array's bytes."""
    csv = hashlib.sha256(record.detectors.to_csv(index=False, float_format="%.6g").encode())
    grid = hashlib.sha256()
    for name, array in sorted(record.spacetime.arrays().items()):
        contiguous = np.ascontiguousarray(array)
        grid.update(name.encode())
        grid.update(str(contiguous.shape).encode())
        grid.update(contiguous.tobytes())
    return csv.hexdigest(), grid.hexdigest()


# Digests of the CA's outputs. The run record (issue 11) left them as commit 8eb6f3c wrote
# them: it changed where outputs are written, not what the CA computes. A kernel change that
# alters outputs on purpose must update these and say why.
STORED_DIGESTS = {
    # Changed once on purpose, by the overtaking-ban fix (issue 12): a slow left-lane
    # vehicle no longer hides a banned one ahead of it. Before it: 9ebad382..., bc65967d...
    ("mexico_cuernavaca.toml", 1): (
        "867e4d4f86aacf6c7587ad6314a72df691813eed792d9863bc0fc324d3fe3fd3",
        "f87b080d1964d3579e23fe22f940ae5935e4118b3e2aeccd06f610c91ae7021c",
    ),
    ("example_toll.toml", 3): (
        "99147adcf307a782f9cba4400c5b3676a006247b3f8ab5b256cb73693d0bd2b0",
        "f8b855dd7df1825e4b93f1fe07bc75b1723870fb218ee9dadb394cb406413144",
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed"), sorted(STORED_DIGESTS))
def test_outputs_are_byte_identical_to_the_stored_digests(name, seed):
    record = run_study(load_topology(packaged_topology_path(name)), seed=seed)
    assert _digests(record) == STORED_DIGESTS[(name, seed)]


@pytest.mark.parametrize("seed", [-1, 2**63, 1.5, True])
def test_a_seed_that_cannot_drive_a_run_is_refused_by_name(seed):
    with pytest.raises(OptionError, match=r"seed .*whole number") as caught:
        run_study(small_topology(), seed=seed)
    assert caught.value.option == "seed"
