"""The run record: one format for every producer, written whole, read back checked."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tomllib
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import pytest
from roads import SMALL_TOLL_TOML, write_topology
from synthetic import queue_table, synthetic_record

from mchca import (
    OutputError,
    OutputExistsError,
    RunDirError,
    RunMetadata,
    RunRecord,
    load_topology,
    read_run,
    run_study,
    topology_from_dict,
)
from mchca.ca.study import run_study_columns
from mchca.record.names import DETECTORS_FILE, METADATA_FILE, SPACETIME_FILE
from mchca.record.staging import PARTIAL_MARK, publish_dir
from mchca.record.travel import TRAVEL_CSV
from sumo_net import run_sumo_study

if TYPE_CHECKING:
    from pathlib import Path


@pytest.fixture(scope="module")
def record() -> RunRecord:
    table = queue_table(
        {"A": 500.0, "B": 1500.0},
        bottleneck_m=2000.0,
        onset_min=10.0,
        front_speed_km_h=10.0,
        duration_min=30.0,
    )
    return synthetic_record(table, source="ca")


def test_a_written_record_reads_back_equal(tmp_path: Path, record: RunRecord) -> None:
    out = record.write(tmp_path / "run")
    back = read_run(out)
    pd.testing.assert_frame_equal(back.detectors, record.detectors, check_dtype=False)
    assert record.spacetime is not None
    assert back.spacetime is not None
    for name, array in record.spacetime.arrays().items():
        assert np.array_equal(back.spacetime.arrays()[name], array, equal_nan=True)
    assert back.metadata == record.metadata


def test_metadata_keeps_common_keys_typed_and_extras_flat(
    tmp_path: Path, record: RunRecord
) -> None:
    out = record.write(tmp_path / "run")
    content = json.loads((out / "run.json").read_text())
    assert content["record_version"] == 1
    assert content["synthetic"] is True  # an extra, at top level
    assert set(content["files"]) == {"detectors.csv", "spacetime.npz"}
    meta = read_run(out).metadata
    assert meta.source == "ca"
    assert meta["synthetic"] is True
    assert meta.get("no-such-key", "absent") == "absent"
    with pytest.raises(ValueError, match="repeat common metadata keys"):
        RunMetadata(**{**_common(meta), "extras": {"seed": 3}}).to_dict()


def _common(meta: RunMetadata) -> dict[str, object]:
    return {
        k: getattr(meta, k)
        for k in (
            "source",
            "seed",
            "options",
            "topology_name",
            "topology_sha256",
            "topology",
            "versions",
            "sim_seconds",
            "wall_seconds",
        )
    }


def test_a_table_without_the_contract_columns_is_refused(record: RunRecord) -> None:
    with pytest.raises(ValueError, match="lacks column"):
        RunRecord(record.detectors.drop(columns=["flow_veh_h"]), record.metadata)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (
            lambda d: (d / "spacetime.npz").write_bytes((d / "spacetime.npz").read_bytes()[:100]),
            "spacetime.npz: damaged",
        ),
        (lambda d: (d / "detectors.csv").unlink(), "detectors.csv: missing"),
        (lambda d: (d / "run.json").unlink(), "run.json: missing"),
        (lambda d: (d / "run.json").write_text('{"source": '), "run.json: damaged"),
        (lambda d: (d / "run.json").write_text("{}"), "record_version None"),
        (lambda d: (d / "detectors.csv").write_text("detector\nA\n"), "checksum differs"),
    ],
)
def test_damaged_or_partial_directories_are_refused(
    tmp_path: Path, record: RunRecord, damage, message: str
) -> None:
    out = record.write(tmp_path / "run")
    damage(out)
    with pytest.raises(RunDirError, match=message):
        read_run(out)


def test_an_existing_directory_is_refused_unless_replaced_whole(
    tmp_path: Path, record: RunRecord
) -> None:
    out = record.write(tmp_path / "run")
    (out / "old_figure.png").write_bytes(b"old")
    with pytest.raises(OutputExistsError):
        record.write(out)
    assert (out / "old_figure.png").exists()  # refused: nothing touched
    record.write(out, replace=True)
    assert not (out / "old_figure.png").exists()  # replaced whole, not merged
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no staging left


@pytest.mark.parametrize("path", ["", "/"])
def test_the_root_and_an_empty_path_are_refused(path: str, record: RunRecord) -> None:
    with pytest.raises(OutputError):
        record.write(path)


def test_a_failed_write_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "run"

    def fail_half_way() -> None:
        with publish_dir(target) as staging:
            (staging / "half.csv").write_text("x")
            raise RuntimeError

    with pytest.raises(RuntimeError):
        fail_half_way()
    assert list(tmp_path.iterdir()) == []


def test_leftovers_of_killed_runs_are_removed_by_the_next_run(
    tmp_path: Path, record: RunRecord
) -> None:
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    host = socket.gethostname()
    killed = tmp_path / f".run{PARTIAL_MARK}{host}-{dead.stdout.strip()}-abc"
    killed.mkdir()
    (killed / "half.xml").write_text("<")
    alive = tmp_path / f".run{PARTIAL_MARK}{host}-{os.getpid()}-xyz"
    alive.mkdir()  # a run still in progress (this process) keeps its staging
    record.write(tmp_path / "run")
    assert not killed.exists()
    assert alive.exists()


@pytest.mark.sumo
def test_ca_and_sumo_records_share_their_common_keys(tmp_path: Path) -> None:
    topology = topology_from_dict(_short(SMALL_TOLL_TOML))
    ca = run_study(topology, seed=4)
    sumo = read_run(run_sumo_study(topology, tmp_path / "sumo", seed=4))
    for meta in (ca.metadata, sumo.metadata):
        common = {k: meta[k] for k in RunMetadata.common_keys()}
        missing = sorted(k for k, v in common.items() if v is None and k != "toll_outflow_veh_h")
        assert missing == [], f"{meta.source} lacks {missing}"
        assert meta.inserted == meta.exited + meta.present_at_end
        assert meta.inserted == meta.inserted_entrance + meta.inserted_on_ramps
        assert meta.exited == meta.exited_end + meta.exited_off_ramps
    assert ca.metadata.topology_sha256 == sumo.metadata.topology_sha256
    assert ca.metadata.seed == sumo.metadata.seed == 4
    assert list(ca.detectors.columns) == list(sumo.detectors.columns)


def _short(text: str) -> dict[str, object]:
    data = tomllib.loads(text)
    data["demand"]["warmup"] = 240
    return data


def test_the_per_lane_grids_can_be_left_unread(tmp_path: Path) -> None:
    topology = load_topology(write_topology(tmp_path, SMALL_TOLL_TOML))
    out = run_study(topology, seed=2).write(tmp_path / "run")
    whole = read_run(out)
    road_only = read_run(out, lanes=False)
    assert whole.spacetime is not None
    assert road_only.spacetime is not None
    assert whole.spacetime.lane_speed_km_h is not None
    assert road_only.spacetime.lane_speed_km_h is None
    assert road_only.spacetime.lane_density_veh_km is None
    for name, array in road_only.spacetime.arrays().items():
        assert np.array_equal(whole.spacetime.arrays()[name], array, equal_nan=True)


def test_a_ca_run_s_columns_are_written_as_its_dataframes_are(tmp_path: Path) -> None:
    columns = run_study_columns(topology_from_dict(_short(SMALL_TOLL_TOML)), seed=6)
    record = columns.to_record()
    assert isinstance(record.detectors, pd.DataFrame)
    assert len(record.tables[TRAVEL_CSV]) > 0
    columns.write(tmp_path / "columns")
    record.write(tmp_path / "frames")
    for name in (DETECTORS_FILE, SPACETIME_FILE, TRAVEL_CSV, METADATA_FILE):
        assert (tmp_path / "columns" / name).read_bytes() == (
            tmp_path / "frames" / name
        ).read_bytes()


@pytest.mark.slow
def test_the_ca_records_and_writes_a_run_without_loading_pandas(tmp_path: Path) -> None:
    topology = write_topology(tmp_path, SMALL_TOLL_TOML)
    code = f"""
import sys
from mchca.cli.main import main
status = main(["run", "--topology", {str(topology)!r}, "--out", {str(tmp_path / "run")!r},
               "--quiet", "--set", "demand.warmup=240"])
print(status, *sorted({{name.split(".")[0] for name in sys.modules}}))
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    status, *loaded = done.stdout.splitlines()[-1].split()
    assert status == "0"
    assert read_run(tmp_path / "run").metadata.source == "ca"
    unused = {"pandas", "tqdm", "matplotlib", "scipy", "comparison", "sumo_net", "dask"}
    assert unused.isdisjoint(loaded)
