"""Shared fixtures: small topologies written as TOML text, so tests read like the docs."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The capacity match caches in $XDG_CACHE_HOME: a session's own, not the user's."""
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("cache"))


SMALL_TOLL_TOML = """
[road]
name = "test road"
length_m = 3000.0

[[sections]]
start_m = 0.0
end_m = 1500.0
lanes = 2

[[sections]]
start_m = 1500.0
end_m = 2700.0
lanes = 1

[[sections]]
start_m = 2700.0
end_m = 3000.0
lanes = 2
speed_limit_km_h = 81.0

[[on_ramps]]
id = "in"
position_m = 600.0
share = 0.1

[[off_ramps]]
id = "out"
position_m = 300.0
share = 0.05

[toll]
capacity_veh_h = 1500.0
booths = 2

[[detectors]]
id = "A"
position_m = 150.0

[[detectors]]
id = "B"
position_m = 2000.0

[demand]
warmup = 500

[[demand.periods]]
duration_min = 10.0
inflow_veh_h = 900.0

[[demand.periods]]
duration_min = 10.0
inflow_veh_h = 1600.0
"""


def write_topology(directory: Path, text: str, name: str = "topology.toml") -> Path:
    path = directory / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture
def small_toll_file(tmp_path: Path) -> Path:
    return write_topology(tmp_path, SMALL_TOLL_TOML)
