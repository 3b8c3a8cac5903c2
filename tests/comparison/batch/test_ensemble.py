"""Ensembles on real Dask clusters running the real CA: every seed, resume, failures, remote.

One local ensemble (2 worker processes, 3 seeds, the 3 km test road) is shared by the tests
of this file; its seed 3 is made to fail by a file standing where its run directory goes.
"""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from comparison import wilson_interval
from comparison.batch.seeds import parse_seeds
from comparison.batch.tasks import run_is_complete, run_tasks
from mchca import load_topology, run_study
from mchca.cli.main import main

SEEDS = (1, 2, 3)
BLOCKED_SEED = 3


def _ensemble_args(topology: Path, out: Path, seeds: str, *extra: str) -> list[str]:
    return [
        "ensemble",
        "--model",
        "ca",
        "--seeds",
        seeds,
        "--topology",
        str(topology),
        "--out",
        str(out),
        "--quiet",
        *extra,
    ]


@pytest.fixture(scope="module")
def topology_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from conftest import SMALL_TOLL_TOML, write_topology  # noqa: PLC0415

    return write_topology(tmp_path_factory.mktemp("topology"), SMALL_TOLL_TOML)


@pytest.fixture(scope="module")
def first_run(
    topology_file: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, int, str]:
    """An ensemble of seeds 1-3 on a local cluster of 2 workers, seed 3 blocked."""
    out = tmp_path_factory.mktemp("ensemble") / "ens"
    (out / "runs").mkdir(parents=True)
    (out / "runs" / f"ca-seed{BLOCKED_SEED:04d}").write_text("in the way\n")
    capture = pytest.MonkeyPatch()
    stderr = Path(tmp_path_factory.mktemp("stderr")) / "stderr.txt"
    with stderr.open("w") as handle:
        capture.setattr(sys, "stderr", handle)
        try:
            status = main(_ensemble_args(topology_file, out, "1-3", "--workers", "2"))
        except SystemExit as exit_:
            status = int(exit_.code or 0)
        finally:
            capture.undo()
    return out, status, stderr.read_text()


@pytest.mark.dask
def test_a_failed_seed_is_reported_while_the_others_complete(
    first_run: tuple[Path, int, str],
) -> None:
    out, status, stderr = first_run
    assert status == 1
    assert f"ca seed {BLOCKED_SEED} failed" in stderr
    assert "names a file, not a directory" in stderr  # refused before the run starts
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs_failed"] == 1
    assert summary["failed"][0]["seed"] == BLOCKED_SEED
    assert summary["runs_done"] == len(SEEDS) - 1
    ensemble = pd.read_csv(out / "ensemble.csv")
    assert sorted(ensemble["seed"].unique()) == [1, 2]
    assert (out / "runs" / f"ca-seed{BLOCKED_SEED:04d}").is_file()  # left as it was


@pytest.mark.dask
def test_every_seed_runs_in_its_own_directory_with_the_one_process_result(
    first_run: tuple[Path, int, str], topology_file: Path, tmp_path: Path
) -> None:
    out, _, _ = first_run
    topology = load_topology(topology_file)
    for seed in (1, 2):
        run_dir = out / "runs" / f"ca-seed{seed:04d}"
        inputs = json.loads((run_dir / "inputs.json").read_text())
        assert inputs["seed"] == seed
        assert len(inputs["inputs_sha256"]) == 64
        meta = json.loads((run_dir / "run.json").read_text())
        assert meta["seed"] == seed
        assert meta["inserted"] == meta["exited"] + meta["present_at_end"]
        # The worker's run equals the same seed run here, byte for byte.
        here = run_study(topology, seed=seed).write(tmp_path / f"here{seed}")
        assert (run_dir / "detectors.csv").read_bytes() == (here / "detectors.csv").read_bytes()
    assert not list((out / "runs").glob(".*partial*"))
    bands = pd.read_csv(out / "bands.csv")
    assert (bands["seeds"] == 2).all()
    low, mid, high = (bands[f"density_veh_km_lane_{q}"] for q in ("p5", "median", "p95"))
    assert ((low <= mid + 1e-9) & (mid <= high + 1e-9)).all()
    ensemble = pd.read_csv(out / "ensemble.csv")
    assert len(ensemble) == 2 * len(topology.detectors)
    report = (out / "report.html").read_text()
    assert report.count("data:image/png;base64,") >= 4
    assert "Expectations judged on the ensemble" in report


@pytest.mark.dask
def test_a_rerun_skips_complete_seeds_and_runs_only_the_missing_one(
    first_run: tuple[Path, int, str], topology_file: Path, tmp_path: Path
) -> None:
    source, _, _ = first_run
    out = tmp_path / "ens"
    shutil.copytree(source, out)
    (out / "runs" / f"ca-seed{BLOCKED_SEED:04d}").unlink()
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/run.json")}
    assert main(_ensemble_args(topology_file, out, "1-3", "--workers", "1")) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["runs_skipped"], summary["runs_done"], summary["runs_failed"]) == (2, 1, 0)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    # A third time nothing runs at all (no cluster is even started).
    assert main(_ensemble_args(topology_file, out, "1-3")) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs_skipped"] == len(SEEDS)
    # Other inputs (here R) are other runs: the stored hash no longer matches.
    other = load_topology(topology_file, {"model.R": "0.3"})
    tasks = run_tasks(
        model="ca",
        seeds=[1],
        topology=other,
        runs_dir=out / "runs",
        car_following="krauss",
        options={},
    )
    assert not run_is_complete(tasks[0])


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _wait_for_worker(address: str, deadline_s: float) -> None:
    from distributed import Client  # noqa: PLC0415

    with Client(address, timeout=deadline_s) as client:
        client.wait_for_workers(1, timeout=deadline_s)


@pytest.mark.dask
def test_a_separate_scheduler_and_worker_give_the_local_results(
    first_run: tuple[Path, int, str], topology_file: Path, tmp_path: Path
) -> None:
    local, _, _ = first_run
    dask = str(Path(sys.executable).with_name("dask"))
    address = f"tcp://127.0.0.1:{_free_port()}"
    logs = (tmp_path / "scheduler.log").open("w"), (tmp_path / "worker.log").open("w")
    processes: list[subprocess.Popen[bytes]] = []
    try:
        processes.append(
            subprocess.Popen(
                [
                    dask,
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    address.rsplit(":", 1)[1],
                    "--no-dashboard",
                ],
                stdout=logs[0],
                stderr=subprocess.STDOUT,
            )
        )
        processes.append(
            subprocess.Popen(
                [dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
                stdout=logs[1],
                stderr=subprocess.STDOUT,
                cwd=tmp_path,
            )
        )
        started = time.monotonic()
        _wait_for_worker(address, 60.0)
        assert time.monotonic() - started < 60.0
        out = tmp_path / "remote"
        assert main(_ensemble_args(topology_file, out, "1-2", "--scheduler", address)) == 0
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in reversed(processes):
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for log in logs:
            log.close()
    for seed in (1, 2):
        name = f"ca-seed{seed:04d}"
        remote = (out / "runs" / name / "detectors.csv").read_bytes()
        assert remote == (local / "runs" / name / "detectors.csv").read_bytes()
    assert pd.read_csv(out / "ensemble.csv")["seed"].nunique() == 2


@pytest.mark.dask
def test_bad_seeds_and_scheduler_end_with_one_line_and_status_2(
    topology_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bad"
    assert main(_ensemble_args(topology_file, out, "3-1")) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mchca ensemble: error: --seeds")
    assert "\n" not in err
    assert main([*_ensemble_args(topology_file, out, "1"), "--model", "cab"]) == 2
    assert "--model" in capsys.readouterr().err
    assert main(_ensemble_args(topology_file, out, "1", "--set", "toll.booths=0")) == 2
    assert "toll.booths" in capsys.readouterr().err
    assert not out.exists()


def test_seed_lists_and_ranges() -> None:
    assert parse_seeds("1-3,7") == [1, 2, 3, 7]
    assert parse_seeds("0") == [0]
    for bad in ("", "a", "2-1", "-1", "1,1", "1-3,2"):
        with pytest.raises(Exception, match="seeds"):
            parse_seeds(bad)


def test_wilson_interval_matches_its_closed_form() -> None:
    z = 1.959964
    # No success in n trials: [0, z^2 / (n + z^2)]; all successes: the mirror image.
    for n in (1, 5, 20):
        low, high = wilson_interval(0, n)
        assert low == 0.0
        assert high == pytest.approx(z * z / (n + z * z))
        assert wilson_interval(n, n) == pytest.approx((1 - high, 1.0))
    low, high = wilson_interval(7, 20)
    assert low < 7 / 20 < high
    # The interval narrows as the trials grow, around the same share.
    widths = [np.subtract(*wilson_interval(k, 4 * k)[::-1]) for k in (5, 50, 500)]
    assert widths[0] > widths[1] > widths[2]
    assert all(np.isnan(wilson_interval(0, 0)))
