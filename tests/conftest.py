"""Shared fixtures: small topologies written as TOML text, so tests read like the docs."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import pytest
from roads import SMALL_TOLL_TOML, write_topology

if TYPE_CHECKING:
    from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The capacity match caches in $XDG_CACHE_HOME: a session's own, not the user's."""
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("cache"))


@pytest.fixture
def small_toll_file(tmp_path: Path) -> Path:
    return write_topology(tmp_path, SMALL_TOLL_TOML)
