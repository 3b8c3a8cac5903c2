"""Bad inputs, as a hostile new user writes them: each is one line on stderr, exit status 2.

Every case checks the exit status, that stderr is exactly one line naming the file (or the
option), the entry and the fault, that no traceback is printed and that nothing is
written: the ``--out`` directory does not exist afterwards, and no staging directory
``.NAME.partial-*`` is left beside it. Most cases run in-process through
``mchca.cli.main.main``; a few go through ``python -m mchca`` to check the exit status end to
end. The topology is the suite's small 3 km toll road (tests/conftest.py).
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from roads import SMALL_TOLL_TOML

from mchca import TopologyError, load_topology, units
from mchca.cli.main import main
from mchca.topology.feasibility import SUMO_ONLY, check_sumo_twin
from mchca.topology.fields import (
    MAX_DETECTOR_ROWS,
    MAX_SPACETIME_VALUES,
)

if TYPE_CHECKING:
    from collections.abc import Sequence

BASE = (
    SMALL_TOLL_TOML
    + """
[detection]
interval_s = 60.0

[vehicles.fast]
vmax_km_h = 135.0

[vehicles.slow]
vmax_km_h = 81.0

[model]
overtaking_ban = true
"""
)
"""The suite's small 3 km toll road, with the entries the cases below edit written out."""

FIRST_PERIOD = "duration_min = 10.0\ninflow_veh_h = 900.0"
SECOND_PERIOD = "duration_min = 10.0\ninflow_veh_h = 1600.0"
SECOND_ON_RAMP = '[[on_ramps]]\nid = "in2"\nposition_m = 1000.0\nshare = 0.05\n\n[[off_ramps]]'
SECOND_OFF_RAMP = '[[off_ramps]]\nid = "out2"\nposition_m = 1200.0\nshare = 0.6\n\n[toll]'
ROAD_3005 = [
    ("length_m = 3000.0", "length_m = 3005.0"),
    ("end_m = 3000.0", "end_m = 3005.0"),
]

Edits = list[tuple[str, str]]


def edited(edits: Edits) -> str:
    """BASE with each (old, new) replacement made; each old text must occur exactly once."""
    text = BASE
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def one(old: str, new: str) -> Edits:
    return [(old, new)]


def add(table: str, line: str) -> Edits:
    """Add ``line`` at the top of ``table`` (e.g. ``[model]``)."""
    return [(f"{table}\n", f"{table}\n{line}\n")]


# (case, edits, entry named, fragment of the message)
TOPOLOGY_CASES: list[tuple[str, Edits, str, str]] = [
    # -- non-finite numbers
    ("road inf", one("length_m = 3000.0", "length_m = inf"), "road.length_m", "finite"),
    ("road nan", one("length_m = 3000.0", "length_m = nan"), "road.length_m", "finite"),
    ("road -inf", one("length_m = 3000.0", "length_m = -inf"), "road.length_m", "finite"),
    ("section end inf", one("end_m = 3000.0", "end_m = inf"), "sections[2].end_m", "finite"),
    (
        "detector position nan",
        one("position_m = 150.0", "position_m = nan"),
        "detectors[0].position_m",
        "finite",
    ),
    (
        "inflow inf",
        one("inflow_veh_h = 900.0", "inflow_veh_h = inf"),
        "demand.periods[0].inflow_veh_h",
        "finite",
    ),
    ("R nan", add("[model]", "R = nan"), "model.R", "finite"),
    ("vmax inf", one("vmax_km_h = 135.0", "vmax_km_h = inf"), "vehicles.fast.vmax_km_h", "finite"),
    (
        "toll capacity inf",
        one("capacity_veh_h = 1500.0", "capacity_veh_h = inf"),
        "toll.capacity_veh_h",
        "finite",
    ),
    ("ramp share nan", one("share = 0.1", "share = nan"), "on_ramps[0].share", "finite"),
    (
        "duration inf",
        one(FIRST_PERIOD, "duration_min = inf\ninflow_veh_h = 900.0"),
        "demand.periods[0].duration_min",
        "finite",
    ),
    (
        "interval nan",
        one("interval_s = 60.0", "interval_s = nan"),
        "detection.interval_s",
        "finite",
    ),
    # -- sizes that cannot be allocated, and the other documented limits
    (
        "road of 1e12 m",
        one("length_m = 3000.0", "length_m = 1e12"),
        "road.length_m",
        "above the limit of 1e+06 m (1000 km)",
    ),
    (
        "section end 1e12 m",
        one("end_m = 3000.0", "end_m = 1e12"),
        "sections[2].end_m",
        "above the limit",
    ),
    (
        "17 lanes",
        one("end_m = 1500.0\nlanes = 2", "end_m = 1500.0\nlanes = 17"),
        "sections[0].lanes",
        "less than or equal to 16",
    ),
    (
        "period of 20000 min",
        one(FIRST_PERIOD, "duration_min = 20000.0\ninflow_veh_h = 900.0"),
        "demand.periods[0].duration_min",
        "above the limit of 10080 min",
    ),
    (
        "schedule of more than seven days",
        [
            (FIRST_PERIOD, "duration_min = 6000.0\ninflow_veh_h = 900.0"),
            (SECOND_PERIOD, "duration_min = 6000.0\ninflow_veh_h = 1600.0"),
        ],
        "demand.periods",
        "seven days",
    ),
    (
        "warm-up of 1e30 steps",
        one("warmup = 500", "warmup = 1000000000000000000000000000000"),
        "demand.warmup",
        "from 0 to 2000000",
    ),
    (
        "space-time grid too large",
        [
            ("length_m = 3000.0", "length_m = 1000000.0"),
            ("end_m = 3000.0", "end_m = 1000000.0"),
            (FIRST_PERIOD, "duration_min = 2000.0\ninflow_veh_h = 900.0"),
            (SECOND_PERIOD, "duration_min = 2000.0\ninflow_veh_h = 1600.0"),
        ],
        "demand.periods",
        f"above the limit of {MAX_SPACETIME_VALUES:.3g}",
    ),
    (
        "detector table too large",
        [
            ("interval_s = 60.0", "interval_s = 1.0"),
            (FIRST_PERIOD, "duration_min = 5000.0\ninflow_veh_h = 900.0"),
            (SECOND_PERIOD, "duration_min = 5000.0\ninflow_veh_h = 1600.0"),
        ],
        "detection.interval_s",
        f"above the limit of {MAX_DETECTOR_ROWS:.3g}",
    ),
    (
        "vmax 1e9 km/h",
        one("vmax_km_h = 135.0", "vmax_km_h = 1e9"),
        "vehicles.fast.vmax_km_h",
        "above the limit of 300 km/h",
    ),
    (
        "speed limit 1e300 km/h",
        one("speed_limit_km_h = 81.0", "speed_limit_km_h = 1e300"),
        "sections[2].speed_limit_km_h",
        "above the limit of 300 km/h",
    ),
    (
        "ban speed 1e300 km/h",
        add("[model]", "ban_min_speed_km_h = 1e300"),
        "model.ban_min_speed_km_h",
        "above the limit of 300 km/h",
    ),
    ("100 booths", one("booths = 2", "booths = 100"), "toll.booths", "less than or equal to 16"),
    # -- cells: the road is whole cells of 7.5 m; shorter than a cell or a step
    (
        "detector in the last partial cell",
        [*ROAD_3005, ("position_m = 2000.0", "position_m = 3001.0")],
        "detectors[1].position_m",
        "last partial cell: the road is modelled as 400 cells = 3000 m",
    ),
    (
        "ramp in the last partial cell",
        [*ROAD_3005, ("position_m = 600.0", "position_m = 3002.0")],
        "on_ramps[0].position_m",
        "last partial cell",
    ),
    (
        "detector shorter than a cell",
        one("position_m = 150.0\n", "position_m = 150.0\nlength_m = 5.0\n"),
        "detectors[0].length_m",
        "shorter than one cell (7.5 m)",
    ),
    (
        "ramp shorter than a cell",
        one("position_m = 600.0\n", "position_m = 600.0\nlength_m = 3.0\n"),
        "on_ramps[0].length_m",
        "shorter than one cell",
    ),
    (
        "section shorter than a cell",
        [
            ("length_m = 3000.0", "length_m = 3003.0"),
            ("end_m = 3000.0", "end_m = 3003.0"),
            ("end_m = 2700.0", "end_m = 3001.0"),
            ("start_m = 2700.0", "start_m = 3001.0"),
        ],
        "sections[2]",
        "shorter than one cell",
    ),
    (
        "period shorter than a step",
        one(FIRST_PERIOD, "duration_min = 0.001\ninflow_veh_h = 900.0"),
        "demand.periods[0].duration_min",
        "shorter than one step",
    ),
    (
        "interval not whole steps",
        one("interval_s = 60.0", "interval_s = 60.5"),
        "detection.interval_s",
        "whole number",
    ),
    (
        "interval longer than the schedule",
        one("interval_s = 60.0", "interval_s = 1500.0"),
        "detection.interval_s",
        "longer than the whole schedule (1200 s)",
    ),
    (
        "default detector length longer than the road",
        add("[detection]", "length_m = 5000.0"),
        "detection.length_m",
        "longer than the road",
    ),
    (
        "detector longer than the road",
        one("position_m = 150.0\n", "position_m = 150.0\nlength_m = 3000.0\n"),
        "detectors[0].position_m",
        "off the road",
    ),
    (
        "ramp longer than the road",
        one("position_m = 600.0\n", "position_m = 600.0\nlength_m = 5000.0\n"),
        "on_ramps[0].position_m",
        "runs past the road end",
    ),
    (
        "vmax longer than the road",
        [
            ("length_m = 3000.0", "length_m = 30.0"),
            ("end_m = 1500.0", "end_m = 10.0"),
            ("start_m = 1500.0", "start_m = 10.0"),
            ("end_m = 2700.0", "end_m = 20.0"),
            ("start_m = 2700.0", "start_m = 20.0"),
            ("end_m = 3000.0", "end_m = 30.0"),
        ],
        "vehicles.fast.vmax_km_h",
        "not shorter than the whole road (4 cells)",
    ),
    (
        "speed limit below a cell per step",
        one("speed_limit_km_h = 81.0", "speed_limit_km_h = 10.0"),
        "sections[2].speed_limit_km_h",
        "below one cell per step",
    ),
    (
        "vmax below a cell per step",
        one("vmax_km_h = 81.0", "vmax_km_h = 20.0"),
        "vehicles.slow.vmax_km_h",
        "below one cell per step",
    ),
    (
        "slow type faster than the fast",
        one("vmax_km_h = 81.0", "vmax_km_h = 150.0"),
        "vehicles.slow.vmax_km_h",
        "faster than the fast type",
    ),
    (
        "inflow above the entry lanes",
        one("inflow_veh_h = 900.0", "inflow_veh_h = 7300.0"),
        "demand.periods[0].inflow_veh_h",
        "entry lane",
    ),
    (
        "on-ramp above one vehicle per step",
        [("share = 0.1", "share = 0.6"), ("inflow_veh_h = 900.0", "inflow_veh_h = 7000.0")],
        "on_ramps[0].share",
        "more than one vehicle per step",
    ),
    (
        "off-ramp above one vehicle per step",
        [("share = 0.05", "share = 0.6"), ("inflow_veh_h = 900.0", "inflow_veh_h = 7000.0")],
        "off_ramps[0].share",
        "more than one vehicle per step",
    ),
    ("booths not the plaza's lanes", one("booths = 2", "booths = 3"), "toll.booths", "plaza"),
    (
        "toll above one vehicle per step",
        one("capacity_veh_h = 1500.0", "capacity_veh_h = 7300.0"),
        "toll.capacity_veh_h",
        "more than one vehicle per step",
    ),
    ("gap", one("start_m = 1500.0", "start_m = 1600.0"), "sections[1].start_m", "gap"),
    ("overlap", one("start_m = 1500.0", "start_m = 1400.0"), "sections[1].start_m", "overlaps"),
    ("road not covered", one("end_m = 3000.0", "end_m = 2900.0"), "sections[2].end_m", "cover"),
    # -- two things in one place; ids
    (
        "overlapping detectors",
        one("position_m = 2000.0", "position_m = 200.0"),
        "detectors[1].position_m",
        "shares cells with 'A'",
    ),
    (
        "two detectors in one place",
        one("position_m = 2000.0", "position_m = 150.0"),
        "detectors[1].position_m",
        "must not overlap",
    ),
    ("duplicate detector id", one('id = "B"', 'id = "A"'), "detectors[1].id", "duplicate"),
    ("empty id", one('id = "A"', 'id = ""'), "detectors[0].id", "must not be empty"),
    ("blank id", one('id = "A"', 'id = "   "'), "detectors[0].id", "must not be empty"),
    ("id with a space around", one('id = "A"', 'id = "A "'), "detectors[0].id", "space"),
    ("id with a comma", one('id = "A"', 'id = "A,C"'), "detectors[0].id", "comma"),
    (
        "duplicate ramp id",
        one("[[off_ramps]]", SECOND_ON_RAMP.replace('"in2"', '"in"')),
        "on_ramps[1].id",
        "duplicate ramp id 'in'",
    ),
    (
        "two on-ramps in one place",
        one("[[off_ramps]]", SECOND_ON_RAMP.replace("1000.0", "650.0")),
        "on_ramps[1].position_m",
        "cannot be in one place",
    ),
    (
        "ramp on a missing lane",
        one("share = 0.1\n", "share = 0.1\nlane = 2\n"),
        "on_ramps[0].lane",
        "does not exist",
    ),
    # -- strict types: no strings for numbers or booleans, no floats for whole numbers
    (
        "boolean as a string",
        one("overtaking_ban = true", 'overtaking_ban = "yes"'),
        "model.overtaking_ban",
        "must be true or false",
    ),
    (
        "boolean as a number",
        one("overtaking_ban = true", "overtaking_ban = 1"),
        "model.overtaking_ban",
        "must be true or false",
    ),
    (
        "false as a string",
        add("[model]", 'plaza_keep_right = "false"'),
        "model.plaza_keep_right",
        "must be true or false",
    ),
    (
        "lanes as a string",
        one("end_m = 1500.0\nlanes = 2", 'end_m = 1500.0\nlanes = "2"'),
        "sections[0].lanes",
        "must be a whole number",
    ),
    (
        "lanes as a float",
        one("end_m = 1500.0\nlanes = 2", "end_m = 1500.0\nlanes = 2.0"),
        "sections[0].lanes",
        "must be a whole number",
    ),
    ("booths 2.5", one("booths = 2", "booths = 2.5"), "toll.booths", "must be a whole number"),
    ("warm-up true", one("warmup = 500", "warmup = true"), "demand.warmup", '"10L"'),
    ("warm-up as a string", one("warmup = 500", 'warmup = "300"'), "demand.warmup", '"10L"'),
    ("warm-up 10l", one("warmup = 500", 'warmup = "10l"'), "demand.warmup", '"10L"'),
    ("warm-up as a float", one("warmup = 500", "warmup = 300.0"), "demand.warmup", '"10L"'),
    ("warm-up negative", one("warmup = 500", "warmup = -3"), "demand.warmup", "from 0 to"),
    (
        "length as a string",
        one("length_m = 3000.0", 'length_m = "3000"'),
        "road.length_m",
        "must be a number",
    ),
    (
        "length as a boolean",
        one("length_m = 3000.0", "length_m = true"),
        "road.length_m",
        "must be a number",
    ),
    (
        "length as a date",
        one("length_m = 3000.0", "length_m = 2024-01-01"),
        "road.length_m",
        "must be a number",
    ),
    ("id as a number", one('id = "A"', "id = 5"), "detectors[0].id", "must be a quoted string"),
    (
        "road name as a number",
        one('name = "test road"', "name = 7"),
        "road.name",
        "string",
    ),
    ("update as a number", add("[model]", "update = 1"), "model.update", "'ordered' or 'parallel'"),
    ("R as a string", add("[model]", 'R = "0.2"'), "model.R", "must be a number"),
    (
        "ramp lane as a float",
        one("share = 0.1\n", "share = 0.1\nlane = 0.0\n"),
        "on_ramps[0].lane",
        "must be a whole number",
    ),
    (
        "share above one",
        one("share = 0.1", "share = 1.5"),
        "on_ramps[0].share",
        "less than or equal",
    ),
    ("negative share", one("share = 0.1", "share = -0.1"), "on_ramps[0].share", "greater than"),
    ("alpha above one", add("[vehicles.fast]", "alpha = 2.0"), "vehicles.fast.alpha", "less than"),
    # -- misspelt keys are named as written, with a suggestion
    (
        "misspelt lanes",
        one("end_m = 1500.0\nlanes = 2", "end_m = 1500.0\nlane = 2"),
        "sections[0].lane",
        "unknown entry; did you mean 'lanes'?",
    ),
    (
        "misspelt length",
        one("length_m = 3000.0", "lenght_m = 3000.0"),
        "road.lenght_m",
        "did you mean 'length_m'?",
    ),
    (
        "misspelt detectors table",
        [('[[detectors]]\nid = "A"', '[[detector]]\nid = "A"')],
        "detector",
        "did you mean 'detectors'?",
    ),
    (
        "misspelt ban",
        one("overtaking_ban = true", "overtaking = true"),
        "model.overtaking",
        "did you mean 'overtaking_ban'?",
    ),
    (
        "misspelt capacity",
        one("capacity_veh_h = 1500.0", "capacity = 1500.0"),
        "toll.capacity",
        "did you mean 'capacity_veh_h'?",
    ),
    (
        "unknown key with no near name",
        add("[road]", "colour = 1"),
        "road.colour",
        "unknown entry; the known ones here are name, length_m",
    ),
    # -- structure
    ("toll as a list", one("[toll]", "[[toll]]"), "toll", "must be a table"),
    ("missing road length", one("length_m = 3000.0\n", ""), "road.length_m", "missing"),
    (
        "empty periods",
        [(FIRST_PERIOD, ""), (SECOND_PERIOD, "")],
        "demand.periods[0].duration_min",
        "missing",
    ),
]


@pytest.fixture
def write(tmp_path: Path):
    def writer(text: str | bytes, name: str = "study.toml") -> Path:
        path = tmp_path / name
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text, encoding="utf-8")
        return path

    return writer


def refused(capsys: pytest.CaptureFixture[str], argv: Sequence[str]) -> str:
    """Run the CLI in-process; check exit status 2 and one line on stderr; return the line."""
    try:
        code = main(list(argv))
    except SystemExit as done:  # argparse's own errors
        code = int(done.code or 0)
    captured = capsys.readouterr()
    assert code == 2, captured
    assert "Traceback" not in captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert captured.out == ""
    return lines[0]


def assert_nothing_written(out: Path) -> None:
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.name}.partial-*"))


def test_the_base_topology_is_valid(write, capsys: pytest.CaptureFixture[str]):
    assert main(["topology", "check", str(write(BASE))]) == 0
    assert ": valid" in capsys.readouterr().out


@pytest.mark.parametrize("command", ["check", "run"])
@pytest.mark.parametrize(
    ("case", "edits", "entry", "fragment"), TOPOLOGY_CASES, ids=[c[0] for c in TOPOLOGY_CASES]
)
def test_bad_topology_is_refused_naming_file_and_entry(
    command, case, edits, entry, fragment, write, tmp_path: Path, capsys
):
    file = write(edited(edits))
    out = tmp_path / "out"
    if command == "check":
        argv = ["topology", "check", str(file)]
    else:
        argv = ["run", "--topology", str(file), "--out", str(out), "--quiet"]
    line = refused(capsys, argv)
    assert f"{file}: {entry}: " in line, (case, line)
    assert fragment in line, (case, line)
    assert sorted(tmp_path.iterdir()) == [file]
    assert_nothing_written(out)


def test_check_says_how_much_of_the_road_the_ca_models(write, capsys):
    file = write(edited(ROAD_3005))
    assert main(["topology", "check", str(file)]) == 0
    assert "3005 m = 400 cells of 7.5 m; the CA models 3000 m" in capsys.readouterr().out


def test_a_byte_order_mark_is_accepted(write):
    with_bom = load_topology(write(b"\xef\xbb\xbf" + BASE.encode(), "bom.toml"))
    assert with_bom == load_topology(write(BASE))


FILE_CASES: list[tuple[str, str | bytes | None, str]] = [
    ("missing file", None, "no such file"),
    ("not UTF-8", BASE.replace("test road", "test road \xe9").encode("latin-1"), "not UTF-8"),
    ("not TOML", '{"road": {"length_m": 3000.0}}', "not valid TOML"),
    ("binary garbage", bytes(range(1, 40)), "not valid TOML"),
    ("duplicate key", BASE.replace("length_m = 3000.0", "length_m = 1.0\nlength_m = 2.0"), "TOML"),
    ("empty file", "", "road: required entry is missing"),
]


@pytest.mark.parametrize(
    ("case", "content", "fragment"), FILE_CASES, ids=[c[0] for c in FILE_CASES]
)
def test_bad_file_is_refused_naming_it(case, content, fragment, write, tmp_path: Path, capsys):
    file = tmp_path / "study.toml" if content is None else write(content)
    out = tmp_path / "out"
    for argv in (
        ["topology", "check", str(file)],
        ["run", "--topology", str(file), "--out", str(out), "--quiet"],
    ):
        line = refused(capsys, argv)
        assert f"{file}: " in line, (case, line)
        assert fragment in line, (case, line)
        assert_nothing_written(out)


def test_a_directory_is_not_a_topology_file(tmp_path: Path, capsys):
    line = refused(capsys, ["topology", "check", str(tmp_path)])
    assert f"{tmp_path}: is a directory" in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_an_unreadable_file_is_refused(write, capsys):
    file = write(BASE)
    file.chmod(0)
    line = refused(capsys, ["topology", "check", str(file)])
    assert f"{file}: cannot read it" in line


# (case, --set arguments, entry named, fragment)
SET_CASES: list[tuple[str, list[str], str, str]] = [
    ("unknown key", ["road.colour=red"], "road.colour", "override: unknown entry"),
    ("misspelt key", ["model.r=0.3"], "model.r", "did you mean 'R'?"),
    ("misspelt list entry key", ["sections.0.lane=1"], "sections.0.lane", "'lanes'"),
    ("boolean as a word", ["model.overtaking_ban=yes"], "model.overtaking_ban", "true or false"),
    ("inf", ["road.length_m=inf"], "road.length_m", "finite"),
    ("nan", ["model.R=nan"], "model.R", "finite"),
    ("huge", ["road.length_m=1e12"], "road.length_m", "above the limit"),
    ("index out of range", ["sections.5.lanes=1"], "sections.5.lanes", "no such list entry"),
    ("index not a number", ["sections.x.lanes=1"], "sections.x.lanes", "no such list entry"),
    ("through a value", ["road.length_m.x=1"], "road.length_m.x", "is a value, not a table"),
    ("a list replaced by a number", ["sections=3"], "sections", "must be a list"),
    ("no sections", ["sections=[]"], "sections", "must have at least one entry"),
    ("a table replaced by a number", ["vehicles.fast=5"], "vehicles.fast", "must be a table"),
    ("empty value", ["road.length_m="], "road.length_m", "must be a number (got '')"),
    ("negative warm-up", ["demand.warmup=-1"], "demand.warmup", "from 0 to"),
    ("warm-up as a float", ["demand.warmup=5.0"], "demand.warmup", '"10L"'),
]


@pytest.mark.parametrize(
    ("case", "sets", "entry", "fragment"), SET_CASES, ids=[c[0] for c in SET_CASES]
)
def test_bad_override_is_refused_naming_file_and_key(
    case, sets, entry, fragment, write, tmp_path: Path, capsys
):
    file = write(BASE)
    out = tmp_path / "out"
    argv = ["run", "--topology", str(file), "--out", str(out), "--quiet"]
    for value in sets:
        argv += ["--set", value]
    line = refused(capsys, argv)
    assert f"{file}: {entry}: " in line, (case, line)
    assert fragment in line, (case, line)
    assert_nothing_written(out)


def test_an_override_may_set_an_optional_entry_of_a_list_item(write):
    topology = load_topology(write(BASE), {"sections.0.speed_limit_km_h": "100"})
    assert topology.sections[0].speed_limit_km_h == 100.0


# (case, argv after the command, the option named, fragment)
OPTION_CASES: list[tuple[str, list[str], str, str]] = [
    ("--set without =", ["run", "--set", "model.R"], "--set", "KEY=VALUE"),
    ("--set without key", ["run", "--set", "=3"], "--set", "KEY=VALUE"),
    ("negative seed", ["run", "--seed", "-1"], "--seed", "0 to 2**63 - 1"),
    ("seed of 2**63", ["run", "--seed", str(2**63)], "--seed", "out of range"),
    ("seed as a word", ["run", "--seed", "many"], "--seed", "whole number"),
    ("seed as a float", ["run", "--seed", "1.5"], "--seed", "whole number"),
    ("negative fd seed", ["fd", "--seed", "-3"], "--seed", "out of range"),
    ("fd warm-up -5", ["fd", "--warmup", "-5"], "warmup", "from 0"),
    ("fd too few steps", ["fd", "--steps", "5"], "steps", "from 20"),
    ("fd steps 1e30", ["fd", "--steps", str(10**30)], "steps", "to 1e+08"),
    ("fd ring of one cell", ["fd", "--length", "1"], "length", "from 2"),
    ("fd ring of 1e12 cells", ["fd", "--length", str(10**12)], "length", "to 1e+06"),
    ("fd vmax 0", ["fd", "--vmax", "0"], "vmax", "from 1"),
    ("fd vmax 1e9", ["fd", "--vmax", str(10**9)], "vmax", "to 100"),
    ("fd R nan", ["fd", "--R", "nan"], "R", "from 0 to 1"),
    ("fd alpha 2", ["fd", "--alpha", "2"], "alpha", "from 0 to 1"),
    ("fd density nan", ["fd", "--densities", "nan"], "--densities", "between 0 and 1"),
    ("fd density inf", ["fd", "--densities", "0.1,inf"], "--densities", "between 0 and 1"),
    ("fd density too low", ["fd", "--length", "10", "--densities", "0.01"], "densities", "0 veh"),
    ("fd lanes 2", ["fd", "--lanes", "2"], "--lanes", "one-lane"),
]


@pytest.mark.parametrize(
    ("case", "args", "option", "fragment"), OPTION_CASES, ids=[c[0] for c in OPTION_CASES]
)
def test_bad_option_is_refused_naming_it(case, args, option, fragment, write, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [*args, "--out", str(out), "--quiet"]
    if args[0] == "run":
        argv += ["--topology", str(write(BASE))]
    line = refused(capsys, argv)
    assert option in line, (case, line)
    assert fragment in line, (case, line)
    assert_nothing_written(out)


def test_out_naming_a_file_is_refused_and_the_file_kept(write, tmp_path: Path, capsys):
    out = tmp_path / "results.txt"
    out.write_text("keep me\n")
    line = refused(capsys, _run_into(out, write))
    assert str(out) in line
    assert out.read_text() == "keep me\n"
    assert not list(tmp_path.glob(".results.txt.partial-*"))


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["plot", "{missing}"], "not a run directory"),
        (["report", "{missing}.csv", "--out", "{out}"], "no such file"),
        (["report", "{study}", "--out", "{out}"], "column(s) detector"),
    ],
    ids=["plot of a missing run", "report of a missing CSV", "report of a TOML file"],
)
def test_a_missing_source_is_named(argv, fragment, write, tmp_path: Path, capsys):
    names = {"missing": str(tmp_path / "nothing"), "out": str(tmp_path / "out")}
    names["study"] = str(write(BASE))
    line = refused(capsys, [a.format(**names) for a in argv])
    assert argv[1].format(**names) in line
    assert fragment in line
    assert_nothing_written(tmp_path / "out")


def test_fd_names_the_warmup_not_the_steps(capsys, tmp_path):
    line = refused(capsys, ["fd", "--warmup", "-5", "--out", str(tmp_path / "fd")])
    assert "--warmup -5: must be from 0" in line  # the library's 'warmup' as the CLI's flag
    assert "steps 5000" not in line


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--set", "road.length_m=inf"],
        ["run", "--seed", "-1"],
        ["topology", "check", "{bad}"],
    ],
    ids=["inf through --set", "negative seed", "bad file"],
)
def test_exit_status_end_to_end(argv, write, tmp_path: Path):
    bad = write(BASE.replace("lanes = 2\n", "lanes = -1\n", 1), "bad.toml")
    out = tmp_path / "out"
    argv = [a.replace("{bad}", str(bad)) for a in argv]
    if argv[0] == "run":
        argv += ["--topology", str(write(BASE)), "--out", str(out), "--quiet"]
    done = subprocess.run(
        [sys.executable, "-m", "mchca", *argv], capture_output=True, text=True, check=False
    )
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.splitlines()) == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert_nothing_written(out)


# -- what only the SUMO twin refuses: the CA accepts it, `topology check` refuses it ---------

SUMO_CASES: list[tuple[str, Edits, str, str]] = [
    (
        "ramp on lane 1",
        one("share = 0.1\n", "share = 0.1\nlane = 1\n"),
        "on_ramps[0].lane",
        "only on the rightmost lane",
    ),
    (
        "ramp into the toll plaza",
        one("position_m = 600.0", "position_m = 2600.0"),
        "on_ramps[0].position_m",
        "reaches into the toll plaza",
    ),
    (
        "ramp up to the road end",
        one("position_m = 600.0", "position_m = 2850.0"),
        "on_ramps[0].position_m",
        "ends at the road end",
    ),
    (
        "overlapping auxiliary lanes",
        one("position_m = 300.0", "position_m = 650.0"),
        "off_ramps[0].position_m",
        "overlaps that of on_ramps[0]",
    ),
    (
        "off-ramp shares above one",
        [("share = 0.05", "share = 0.6"), ("[toll]", SECOND_OFF_RAMP)],
        "off_ramps",
        "add up to 1.2",
    ),
    (
        "toll above the SUMO gate",
        one("capacity_veh_h = 1500.0", "capacity_veh_h = 4000.0"),
        "toll.capacity_veh_h",
        "1800 veh/h per booth",
    ),
    (
        "toll no gate cycle matches",
        one("capacity_veh_h = 1500.0", "capacity_veh_h = 1.0"),
        "toll.capacity_veh_h",
        "cannot be matched",
    ),
]


@pytest.mark.parametrize(
    ("case", "edits", "entry", "fragment"), SUMO_CASES, ids=[c[0] for c in SUMO_CASES]
)
def test_sumo_only_fault_is_marked_and_accepted_by_the_ca(case, edits, entry, fragment, write):
    file = write(edited(edits))
    topology = load_topology(file)  # the CA accepts it
    with pytest.raises(TopologyError) as caught:
        load_topology(file, sumo_twin=True)
    err = caught.value
    assert (err.source, err.entry) == (str(file), entry), (case, str(err))
    assert fragment in err.message, (case, str(err))
    assert err.message.endswith(SUMO_ONLY)
    assert "\n" not in str(err)
    with pytest.raises(TopologyError, match=r"\(SUMO twin only; the CA accepts it\)$"):
        check_sumo_twin(topology, str(file))


def test_the_packaged_topologies_suit_the_sumo_twin():
    from mchca.topology.load import EXAMPLE_TOPOLOGY, packaged_topology_path  # noqa: PLC0415
    from sumo_net import road_layout  # noqa: PLC0415 - only this test builds a twin's layout

    for path in (None, packaged_topology_path(EXAMPLE_TOPOLOGY)):
        topology = load_topology(path, sumo_twin=True)
        layout = road_layout(topology)
        # The twin spans the topology's road, edge after edge with no gap; the CA models its
        # whole cells, less than one cell shorter.
        assert layout.road_length_m == pytest.approx(topology.road.length_m)
        assert 0 <= layout.road_length_m - units.cell_to_m(topology.cells) < units.CELL_M
        assert layout.edges[0].start_m == 0.0
        for before, after in itertools.pairwise(layout.edges):
            assert after.start_m == pytest.approx(before.end_m)
        assert layout.edges[-1].end_m == pytest.approx(layout.road_length_m)


@pytest.mark.sumo
@pytest.mark.parametrize("command", ["check", "sumo"])
@pytest.mark.parametrize(
    ("case", "edits", "entry", "fragment"), SUMO_CASES[:2], ids=[c[0] for c in SUMO_CASES[:2]]
)
def test_sumo_only_fault_is_refused_by_check_and_sumo(
    command, case, edits, entry, fragment, write, tmp_path: Path, capsys
):
    file = write(edited(edits))
    out = tmp_path / "out"
    if command == "check":
        argv = ["topology", "check", str(file)]
    else:
        argv = ["sumo", "--topology", str(file), "--out", str(out), "--quiet"]
    line = refused(capsys, argv)
    assert f"{file}: {entry}: " in line, (case, line)
    assert fragment in line, (case, line)
    assert line.endswith(SUMO_ONLY), line
    assert_nothing_written(out)


# -- output directories and damaged run files (the lead's run record) -------------------------

SHORT_RUN = [
    *("--set", "demand.warmup=100"),
    *("--set", "demand.periods.0.duration_min=2"),
    *("--set", "demand.periods.1.duration_min=1"),
]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One valid CA run of the base topology (its directory; copy it before damaging it)."""
    root = tmp_path_factory.mktemp("finished")
    file = root / "study.toml"
    file.write_text(BASE, encoding="utf-8")
    out = root / "run"
    argv = ["run", "--topology", str(file), "--out", str(out), "--quiet", *SHORT_RUN]
    assert main(argv) == 0
    return out


def _copy_run(finished_run: Path, tmp_path: Path) -> Path:
    import shutil  # noqa: PLC0415

    copy = tmp_path / "run"
    shutil.copytree(finished_run, copy)
    return copy


def _run_into(out: Path, write, *extra: str) -> list[str]:
    return ["run", "--topology", str(write(BASE)), "--out", str(out), "--quiet", *SHORT_RUN, *extra]


def test_an_existing_run_directory_is_refused_without_force(write, tmp_path: Path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old-figure.png").write_bytes(b"old")
    line = refused(capsys, _run_into(out, write))
    assert str(out) in line
    assert "--force" in line
    assert sorted(p.name for p in out.iterdir()) == ["old-figure.png"]
    assert not list(tmp_path.glob(".out.partial-*"))


def test_force_replaces_the_run_directory_whole(write, tmp_path: Path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old-figure.png").write_bytes(b"old")
    assert main([*_run_into(out, write), "--force"]) == 0
    capsys.readouterr()
    assert not (out / "old-figure.png").exists()
    assert (out / "detectors.csv").is_file()


def test_out_empty_is_refused(write, tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(tmp_path)
    file = write(BASE)
    line = refused(capsys, ["run", "--topology", str(file), "--out", "", "--quiet", *SHORT_RUN])
    assert "out" in line
    assert sorted(tmp_path.iterdir()) == [file]


@pytest.mark.skipif(os.access("/", os.W_OK), reason="would write into / if not refused")
def test_out_root_is_refused(write, capsys):
    line = refused(capsys, _run_into(Path("/"), write))
    assert "/" in line


@pytest.mark.parametrize("out", [".", ".."], ids=["the working directory", "above it"])
def test_out_the_working_directory_is_refused(out, write, tmp_path: Path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    file = write(BASE)
    line = refused(capsys, ["run", "--topology", str(file), "--out", out, "--quiet", *SHORT_RUN])
    assert "working directory" in line
    assert sorted(tmp_path.iterdir()) == [file, work]
    assert not any(work.iterdir())


def _dead_pid() -> int:
    """The id of a process that has finished (as a killed run's would be)."""
    done = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        check=True,
        capture_output=True,
        text=True,
    )
    return int(done.stdout)


def test_leftovers_of_a_killed_run_are_removed_by_the_next(write, tmp_path: Path, capsys):
    import socket  # noqa: PLC0415

    leftover = tmp_path / f".out.partial-{socket.gethostname()}-{_dead_pid()}-abc123"
    leftover.mkdir()
    (leftover / "half.csv").write_text("x\n")
    assert main(_run_into(tmp_path / "out", write)) == 0
    capsys.readouterr()
    assert not leftover.exists()
    assert (tmp_path / "out" / "detectors.csv").is_file()


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


DAMAGES = [
    ("truncated spacetime.npz", "spacetime.npz", _truncate),
    ("truncated run.json", "run.json", _truncate),
    ("run.json not an object", "run.json", lambda p: p.write_text("[1, 2]\n")),
    ("missing detectors.csv", "detectors.csv", Path.unlink),
]


@pytest.mark.parametrize("command", ["plot", "report"])
@pytest.mark.parametrize(("case", "name", "damage"), DAMAGES, ids=[d[0] for d in DAMAGES])
def test_a_damaged_run_file_is_named(
    command, case, name, damage, finished_run: Path, tmp_path: Path, capsys
):
    run = _copy_run(finished_run, tmp_path)
    damage(run / name)
    out = tmp_path / "figures"
    if command == "plot":
        argv = ["plot", str(run), "--out", str(out)]
    else:
        argv = ["report", str(run), str(finished_run), "--out", str(out)]
    line = refused(capsys, argv)
    assert str(run / name) in line, (case, line)
    assert_nothing_written(out)


OBSERVED_FAULTS = [("inf flow", "inf"), ("negative flow", "-5")]


@pytest.mark.parametrize(("case", "value"), OBSERVED_FAULTS, ids=[o[0] for o in OBSERVED_FAULTS])
def test_report_refuses_bad_observed_flows_naming_row_and_column(
    case, value, finished_run: Path, tmp_path: Path, capsys
):
    import pandas as pd  # noqa: PLC0415

    table = pd.read_csv(finished_run / "detectors.csv")
    table["flow_veh_h"] = table["flow_veh_h"].astype(float)
    table.loc[1, "flow_veh_h"] = float(value)
    observed = tmp_path / "observed.csv"
    table.to_csv(observed, index=False)
    out = tmp_path / "report"
    line = refused(capsys, ["report", str(finished_run), str(observed), "--out", str(out)])
    assert str(observed) in line, (case, line)
    assert "flow_veh_h" in line
    assert "row" in line
    assert_nothing_written(out)


def test_the_finished_run_is_whole(finished_run: Path):
    """The fixture the lead's tests damage is a complete run (so their failures are real)."""
    meta = json.loads((finished_run / "run.json").read_text())
    assert meta["seed"] == 1
    with np.load(finished_run / "spacetime.npz") as data:
        assert data["speed_km_h"].ndim == 2
