"""Outputs never replace or mix what a command reads, nor what another command writes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from roads import SMALL_TOLL_TOML, write_topology

from mchca import output_lock, read_run
from mchca.cli.main import main

ROOT = Path(__file__).resolve().parents[3]

SHORT_RUN = [
    *("--set", "demand.warmup=100"),
    *("--set", "demand.periods.0.duration_min=2"),
    *("--set", "demand.periods.1.duration_min=1"),
    *("--set", "detection.interval_s=60"),
]


def _command(topology: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "mchca", "run", "--topology", str(topology), "--out", str(out)]


def _start(argv: list[str]) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [*argv, "--quiet", *SHORT_RUN],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _refused(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    try:
        code = main(argv)
    except SystemExit as done:
        code = int(done.code or 0)
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(lines) == 1
    return lines[0]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real, short CA run of the small toll road."""
    base = tmp_path_factory.mktemp("run")
    topology = write_topology(base, SMALL_TOLL_TOML)
    out = base / "ca"
    argv = ["run", "--topology", str(topology), "--out", str(out), "--quiet", *SHORT_RUN]
    assert main(argv) == 0
    return out


def test_a_report_into_its_own_run_is_refused_even_with_force(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = sorted(p.name for p in run_dir.iterdir())
    line = _refused(capsys, ["report", str(run_dir), "--out", str(run_dir), "--force"])
    assert "is the input" in line
    assert sorted(p.name for p in run_dir.iterdir()) == before
    read_run(run_dir)


@pytest.mark.parametrize("where", ["above", "inside"])
def test_an_out_above_or_inside_a_source_is_refused(
    where: str, run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = run_dir.parent if where == "above" else run_dir / "report"
    line = _refused(capsys, ["report", str(run_dir), "--out", str(out), "--force"])
    assert str(run_dir) in line
    assert not (run_dir / "report").exists()
    read_run(run_dir)


def test_a_run_into_the_directory_of_its_topology_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "study").mkdir()
    topology = write_topology(tmp_path / "study", SMALL_TOLL_TOML)
    argv = ["run", "--topology", str(topology), "--out", str(tmp_path / "study"), "--force"]
    line = _refused(capsys, [*argv, "--quiet", *SHORT_RUN])
    assert "holds the input" in line
    assert topology.read_text() == SMALL_TOLL_TOML


def test_a_run_is_not_judged_against_another_road(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    longer = SMALL_TOLL_TOML.replace("length_m = 3000.0", "length_m = 30000.0").replace(
        "end_m = 3000.0", "end_m = 30000.0"
    )
    other = write_topology(tmp_path, longer, "long.toml")
    out = tmp_path / "report"
    line = _refused(capsys, ["report", str(run_dir), "--topology", str(other), "--out", str(out)])
    assert "3000 m" in line
    assert "30000 m" in line
    assert not out.exists()


def test_a_plot_into_a_report_is_refused(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    report = tmp_path / "report"
    report.mkdir()
    (report / "summary.json").write_text("{}")
    line = _refused(capsys, ["plot", str(run_dir), "--out", str(report)])
    assert "holds a report" in line
    assert sorted(p.name for p in report.iterdir()) == ["summary.json"]


@pytest.mark.slow
def test_a_second_writer_is_refused_while_the_first_holds_the_output(tmp_path: Path) -> None:
    topology = write_topology(tmp_path, SMALL_TOLL_TOML)
    out = tmp_path / "out"
    with output_lock(out):
        second = _start([*_command(topology, out), "--force"])
        _, err = second.communicate(timeout=120)
    assert second.returncode == 2
    assert "another command is writing" in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_eight_runs_at_once_into_one_out_leave_one_whole_run(tmp_path: Path) -> None:
    topology = write_topology(tmp_path, SMALL_TOLL_TOML)
    out = tmp_path / "out"
    runs = [_start(_command(topology, out)) for _ in range(8)]
    outcomes = [(run, *run.communicate(timeout=600)) for run in runs]
    wrote = [run for run, stdout, _ in outcomes if stdout.startswith("wrote")]
    refused = [(run, err) for run, _, err in outcomes if run.returncode == 2]
    assert len(wrote) == 1
    assert wrote[0].returncode == 0
    assert len(refused) == 7
    assert all(len(err.strip().splitlines()) == 1 for _, err in refused)
    record = read_run(out)
    assert record.metadata.source == "ca"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "topology.toml"]
