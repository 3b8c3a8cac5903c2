"""Inputs that are not regular files, and names too long for the file system."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from roads import SMALL_TOLL_TOML, write_topology

from mchca import (
    InputError,
    OutputError,
    TopologyError,
    check_input_dir,
    check_input_file,
    check_input_path,
    load_topology,
    publish_dir,
)
from mchca.files import NAME_MAX_BYTES, fit_name
from mchca.record.staging import PARTIAL_MARK

ROOT = Path(__file__).resolve().parents[3]


def _mchca(*argv: str, timeout: float) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "mchca", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        check=False,
    )


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "pipe.toml"
    os.mkfifo(path)
    return path


def test_a_fifo_is_refused_before_it_is_opened(fifo: Path) -> None:
    with pytest.raises(InputError, match="named pipe") as refused:
        check_input_file(fifo, "observed CSV")
    assert str(fifo) in str(refused.value)
    assert "observed CSV" in str(refused.value)


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv",
    [
        ["topology", "check", "{fifo}"],
        ["run", "--topology", "{fifo}", "--out", "{out}"],
        ["report", "{fifo}", "--out", "{out}"],
        ["report", "{run}", "--pems-stations", "{fifo}", "--out", "{out}"],
    ],
    ids=["topology check", "run --topology", "report source", "report --pems-stations"],
)
def test_a_fifo_argument_ends_the_command_in_a_second(
    argv: list[str], fifo: Path, tmp_path: Path
) -> None:
    names = {"fifo": str(fifo), "out": str(tmp_path / "out"), "run": str(tmp_path)}
    # the interpreter's start and the imports take part of the limit; the refusal is quick
    done = _mchca(*(a.format(**names) for a in argv), timeout=20)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2
    assert len(lines) == 1
    assert str(fifo) in lines[0]
    assert "named pipe" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_fifo_refusal_takes_under_a_second_once_loaded(fifo: Path) -> None:
    script = (
        "import time, mchca; load = mchca.load_topology; t = time.perf_counter()\n"
        f"try: load({str(fifo)!r})\n"
        "except mchca.TopologyError as e: print(time.perf_counter() - t, e)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=30,
        env=env,
        check=False,
    )
    seconds, _, message = done.stdout.partition(" ")
    assert float(seconds) < 1.0
    assert "named pipe" in message


def test_a_device_is_not_read_as_a_topology() -> None:
    with pytest.raises(TopologyError, match="character device"):
        load_topology("/dev/zero")


def test_a_socket_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "s.csv"
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(path))
        with pytest.raises(InputError, match="socket"):
            check_input_path(path, "run directory or CSV file")


def test_a_symlink_loop_is_refused(tmp_path: Path) -> None:
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    with pytest.raises(TopologyError, match="symbolic link loop"):
        load_topology(loop)


def test_a_link_to_a_regular_file_is_accepted(tmp_path: Path) -> None:
    file = write_topology(tmp_path, SMALL_TOLL_TOML)
    link = tmp_path / "link.toml"
    link.symlink_to(file)
    assert load_topology(link) == load_topology(file)


def test_a_file_where_a_directory_is_expected_is_refused(tmp_path: Path) -> None:
    file = write_topology(tmp_path, SMALL_TOLL_TOML)
    with pytest.raises(InputError, match="not a directory"):
        check_input_dir(file, "run directory")
    assert check_input_dir(tmp_path, "run directory") == tmp_path


def test_a_name_over_255_bytes_is_refused_in_one_line(tmp_path: Path) -> None:
    long = tmp_path / ("t" * 300 + ".toml")
    with pytest.raises(TopologyError, match="over the file system's 255") as refused:
        load_topology(long)
    assert "\n" not in str(refused.value)
    with (
        pytest.raises(OutputError, match="over the file system's 255"),
        publish_dir(tmp_path / ("o" * 300)),
    ):
        pass


def test_a_legal_250_byte_output_name_is_published(tmp_path: Path) -> None:
    target = tmp_path / ("r" * 250)
    with publish_dir(target) as staging:
        assert len(os.fsencode(staging.name)) <= NAME_MAX_BYTES
        assert PARTIAL_MARK in staging.name
        (staging / "detectors.csv").write_text("x\n")
    assert (target / "detectors.csv").read_text() == "x\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]  # no staging, no lock


def test_shortened_names_fit_and_stay_apart() -> None:
    suffix = PARTIAL_MARK + "host-1234-abcdefgh"
    first = fit_name(".", "a" * 250 + "1", suffix)
    second = fit_name(".", "a" * 250 + "2", suffix)
    assert first != second
    assert len(os.fsencode(first)) <= NAME_MAX_BYTES
    assert len(os.fsencode(fit_name(".", "é" * 200, suffix))) <= NAME_MAX_BYTES
    assert fit_name(".", "short", suffix) == ".short" + suffix
