"""The command line: outputs, one-line errors with exit status 2, help with examples."""

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from mchca import DETECTOR_COLUMNS
from mchca.cli.main import build_parser, main

SHORT = ["--set", "demand.warmup=200", "--set", "demand.periods.1.duration_min=5"]


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mchca", *args], capture_output=True, text=True, check=False
    )


def test_run_writes_outputs(small_toll_file: Path, tmp_path: Path):
    out = tmp_path / "ca"
    code = main(
        [
            "run",
            "--topology",
            str(small_toll_file),
            "--out",
            str(out),
            "--quiet",
            "--seed",
            "3",
            *SHORT,
        ]
    )
    assert code == 0
    table = pd.read_csv(out / "detectors.csv")
    assert tuple(table.columns) == DETECTOR_COLUMNS
    meta = json.loads((out / "run.json").read_text())
    for key in (
        "seed",
        "options",
        "topology_sha256",
        "versions",
        "vehicle_updates",
        "sim_seconds",
        "inserted",
        "exited",
        "present_at_end",
        "backlog_at_end",
        "dropped",
        "collision_clamps",
        "toll_outflow_veh_h",
    ):
        assert key in meta
    assert meta["seed"] == 3
    assert meta["options"]["set"]["demand.warmup"] == "200"
    assert (out / "spacetime.npz").is_file()


@pytest.mark.slow
def test_topology_check_prints_a_summary(small_toll_file: Path):
    done = run_cli("topology", "check", str(small_toll_file))
    assert done.returncode == 0
    assert "3000 m = 400 cells" in done.stdout
    assert "toll: 1500 veh/h over 2 booth(s)" in done.stdout


BAD_RUNS = [
    ("unknown --set key", ["--set", "road.colour=red"], "road.colour"),
    ("bad --set syntax", ["--set", "model.R"], "KEY=VALUE"),
    ("bad option value", ["--set", "model.R=2"], "model.R"),
    ("missing file", ["--topology", "/nonexistent/t.toml"], "no such file"),
    ("bad seed", ["--seed", "many"], "--seed"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("case", "args", "fragment"), BAD_RUNS, ids=[b[0] for b in BAD_RUNS])
def test_bad_input_is_one_line_exit_2_and_no_output(
    case, args, fragment, tmp_path: Path, small_toll_file: Path
):
    out = tmp_path / "out"
    base = ["run", "--out", str(out), "--quiet"]
    if "--topology" not in args:
        base += ["--topology", str(small_toll_file)]
    done = run_cli(*base, *args)
    assert done.returncode == 2, case
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert fragment in lines[0]
    assert not out.exists()
    assert not list(tmp_path.glob(".out.partial-*"))


@pytest.mark.slow
def test_bad_topology_file_names_file_and_entry(tmp_path: Path, small_toll_file: Path):
    text = small_toll_file.read_text().replace("lanes = 1\n", "lanes = -1\n", 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    done = run_cli("topology", "check", str(bad))
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert f"{bad}: sections[1].lanes:" in done.stderr


@pytest.mark.slow
def test_fd_writes_csv_and_png(tmp_path: Path):
    out = tmp_path / "fd"
    code = main(
        [
            "fd",
            "--length",
            "200",
            "--vmax",
            "5",
            "--R",
            "0.2",
            "--alpha",
            "0.75",
            "--densities",
            "0.1,0.3",
            "--steps",
            "200",
            "--warmup",
            "50",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    table = pd.read_csv(out / "fd.csv")
    assert list(table.columns) == ["density", "flow", "speed"]
    assert table["density"].tolist() == [0.1, 0.3]
    assert (out / "fd.png").stat().st_size > 1000
    meta = json.loads((out / "fd.json").read_text())
    # 20 and 60 vehicles on 200 cells, each ring 50 warm-up steps + 20 batches of 10
    assert meta["vehicle_updates"] == (20 + 60) * (50 + 200)
    assert meta["sim_seconds"] == 2 * (50 + 200)
    assert meta["wall_seconds"] > 0


@pytest.mark.slow
def test_fd_rejects_bad_densities(tmp_path: Path):
    done = run_cli("fd", "--densities", "0.2,1.5", "--out", str(tmp_path / "fd"))
    assert done.returncode == 2
    assert "--densities" in done.stderr


COMMANDS = [
    "observed reconstruct",
    "topology",
    "run",
    "fd",
    "plot",
    "sumo",
    "pair",
    "capacity",
    "report",
]


@pytest.mark.parametrize("command", [*COMMANDS, "ensemble", "sweep"])
def test_every_command_has_help_with_examples(command, capsys):
    parser = build_parser()
    with pytest.raises(SystemExit) as caught:
        parser.parse_args([*command.split(), "--help"])
    assert caught.value.code == 0
    assert "examples:" in capsys.readouterr().out


def test_the_parser_loads_no_package_but_mchca():
    """``mchca --help`` and ``mchca run`` stay fast: sumo_net, comparison and pandas load
    only with a command that uses them (a test in test_record.py runs the whole run)."""
    code = (
        "import sys; from mchca.cli.main import build_parser;"
        "build_parser().parse_args(['run']);"
        "print(*sorted({name.split('.')[0] for name in sys.modules}))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(done.stdout.split())
    assert "mchca" in loaded
    assert loaded.isdisjoint({"sumo_net", "comparison", "pandas", "matplotlib", "dask", "numba"})
