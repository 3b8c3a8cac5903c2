"""Ranges and cluster settings that cannot run are refused before anything starts.

Each case goes through ``mchca.cli.main.main`` on the suite's small toll road and checks
exit status 2, one line on stderr naming the fault, nothing written, and that the refusal
came quickly (before any list of runs was built or any cluster started).
"""

from __future__ import annotations

import os
import socket
import time
import tracemalloc
from typing import TYPE_CHECKING

import pytest

from comparison.batch.seeds import MAX_RUNS, parse_seeds
from comparison.batch.sweep import parse_vary
from mchca.cli.main import main

if TYPE_CHECKING:
    from pathlib import Path


def _refused(args: list[str], capsys: pytest.CaptureFixture[str], out: Path) -> tuple[str, float]:
    """Run the command; check status 2, one line on stderr, nothing written; (line, seconds)."""
    started = time.monotonic()
    status = main([*args, "--out", str(out), "--quiet"])
    elapsed = time.monotonic() - started
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1, err
    assert "Traceback" not in err
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.name}.partial-*"))
    return err.strip(), elapsed


def test_a_billion_seeds_are_counted_not_listed() -> None:
    tracemalloc.start()
    try:
        with pytest.raises(Exception, match=f"more than {MAX_RUNS} runs"):
            parse_seeds("1-1000000000")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000  # bytes: a list of a billion seeds would take 8 GB and more
    assert len(parse_seeds(f"1-{MAX_RUNS}")) == MAX_RUNS


def test_overlapping_ranges_are_a_seed_given_twice() -> None:
    assert parse_seeds("5-9,1-4") == [5, 6, 7, 8, 9, 1, 2, 3, 4]
    for twice in ("1-10,10", "1-60000,50000-60000", "7,3-8"):
        with pytest.raises(Exception, match="given twice"):
            parse_seeds(twice)


@pytest.mark.parametrize(
    ("model", "seed", "ceiling"),
    [("ca", 2**63, 2**63 - 1), ("sumo", 2**31, 2**31 - 1), ("pair", 2**31, 2**31 - 1)],
)
def test_a_seed_past_what_the_model_takes_is_refused_before_any_run(
    model: str,
    seed: int,
    ceiling: int,
    small_toll_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = ["ensemble", "--model", model, "--topology", str(small_toll_file)]
    line, _ = _refused([*args, "--seeds", f"1,{seed}"], capsys, tmp_path / "ens")
    assert str(seed) in line
    assert str(ceiling) in line


def test_more_runs_than_the_ceiling_in_a_sweep_are_refused(
    small_toll_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 3 values x 40000 seeds = 120000 runs, each seed list alone under the ceiling
    args = ["sweep", "--topology", str(small_toll_file), "--vary", "model.R=0.1,0.2,0.3"]
    line, elapsed = _refused([*args, "--seeds", "1-40000"], capsys, tmp_path / "sweep")
    assert f"more than {MAX_RUNS} runs" in line
    assert elapsed < 10.0


def test_ten_thousand_workers_are_refused_with_the_ceiling(
    small_toll_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["ensemble", "--topology", str(small_toll_file), "--seeds", "1"]
    line, _ = _refused([*args, "--workers", "10000"], capsys, tmp_path / "ens")
    assert "10000" in line
    assert str(4 * (os.cpu_count() or 1)) in line
    line, _ = _refused([*args, "--workers", "0"], capsys, tmp_path / "ens")
    assert "workers" in line


def test_an_unknown_scheduler_scheme_is_refused_with_the_known_ones(
    small_toll_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["ensemble", "--topology", str(small_toll_file), "--seeds", "1"]
    line, _ = _refused([*args, "--scheduler", "bogus://x"], capsys, tmp_path / "ens")
    assert "bogus://x" in line
    assert "tcp" in line
    line, _ = _refused([*args, "--scheduler", "tcp://"], capsys, tmp_path / "ens")
    assert "tcp://" in line


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.mark.dask
def test_a_closed_port_is_refused_after_the_timeout_not_half_a_minute(
    small_toll_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    address = f"tcp://127.0.0.1:{_closed_port()}"
    args = ["ensemble", "--topology", str(small_toll_file), "--seeds", "1"]
    started = time.monotonic()
    line, _ = _refused(
        [*args, "--scheduler", address, "--scheduler-timeout", "1"], capsys, tmp_path / "ens"
    )
    assert address in line
    assert time.monotonic() - started < 10.0  # seconds: 1 s to wait, the rest to start
    line, _ = _refused(
        [*args, "--scheduler", address, "--scheduler-timeout", "0"], capsys, tmp_path / "ens"
    )
    assert "timeout" in line


def test_sweep_values_that_read_the_same_are_given_twice(
    small_toll_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for same in ("model.R=0.1,0.10", "toll.capacity_veh_h=3000,3000.0", "model.R=0.1,1e-1"):
        with pytest.raises(Exception, match="same value"):
            parse_vary(same)
    assert parse_vary("model.R=0.1,0.12")[1] == ["0.1", "0.12"]
    args = ["sweep", "--topology", str(small_toll_file), "--seeds", "1"]
    line, _ = _refused([*args, "--vary", "model.R=0.1,0.10"], capsys, tmp_path / "sweep")
    assert "0.1 and 0.10" in line
