"""The run record's CSV writer gives pandas' bytes exactly, whatever the table holds; the
recorded package versions are the installed ones."""

from __future__ import annotations

from importlib import metadata
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mchca.record.codec import write_csv
from mchca.record.versions import _VERSIONED, package_versions

if TYPE_CHECKING:
    from pathlib import Path


FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)
TEXT = st.one_of(st.none(), st.text(max_size=6))


@pytest.mark.slow
@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(
    floats=st.lists(FLOATS, min_size=0, max_size=30),
    whole=st.lists(st.integers(-(2**62), 2**62), min_size=30, max_size=30),
    text=st.lists(TEXT, min_size=30, max_size=30),
    float_format=st.sampled_from(["%.9g", "%.6g", "%.3f"]),
)
def test_any_table_is_written_as_pandas_writes_it(
    tmp_path_factory: pytest.TempPathFactory,
    floats: list[float],
    whole: list[int],
    text: list[str | None],
    float_format: str,
) -> None:
    rows = len(floats)
    table = pd.DataFrame(
        {
            "x_min": floats,
            "vehicle": whole[:rows],
            "entry": pd.array(text[:rows], dtype="string"),
            "kind": pd.Series(text[:rows], dtype=object),
        }
    )
    directory = tmp_path_factory.mktemp("csv")
    write_csv(table, directory / "fast.csv", float_format=float_format)
    table.to_csv(directory / "pandas.csv", index=False, float_format=float_format)
    assert (directory / "fast.csv").read_bytes() == (directory / "pandas.csv").read_bytes()
    # The same table as columns (arrays, or lists as a run's detector rows give them).
    columns = {name: table[name].to_numpy() for name in table.columns}
    columns["kind"] = text[:rows]
    write_csv(columns, directory / "columns.csv", float_format=float_format)
    pd.DataFrame(columns).to_csv(directory / "frame.csv", index=False, float_format=float_format)
    assert (directory / "columns.csv").read_bytes() == (directory / "frame.csv").read_bytes()


def test_a_run_s_trip_times_are_written_as_pandas_writes_them(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    steps = rng.integers(-6000, 20000, size=5000)
    table = pd.DataFrame(
        {
            "vehicle": np.arange(5000),
            "type": pd.array(rng.choice(["fast", "slow"], 5000), dtype="string"),
            "entry_min": steps / 60.0,
            "exit_min": np.where(steps % 7 == 0, np.nan, (steps + 300) / 60.0),
        }
    )
    write_csv(table, tmp_path / "fast.csv", float_format="%.9g")
    table.to_csv(tmp_path / "pandas.csv", index=False, float_format="%.9g")
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()


STRINGS = st.text(alphabet=st.sampled_from(list('ab ,"\n\r')), max_size=4)


@pytest.mark.slow
@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(strings=st.lists(STRINGS, min_size=0, max_size=20), width=st.integers(1, 3))
def test_columns_of_strings_only_are_quoted_as_pandas_quotes_them(
    tmp_path_factory: pytest.TempPathFactory, strings: list[str], width: int
) -> None:
    table = pd.DataFrame({f"text{i}": pd.Series(strings, dtype=object) for i in range(width)})
    directory = tmp_path_factory.mktemp("csv")
    write_csv(table, directory / "fast.csv", float_format="%.9g")
    table.to_csv(directory / "pandas.csv", index=False, float_format="%.9g")
    assert (directory / "fast.csv").read_bytes() == (directory / "pandas.csv").read_bytes()


def test_recorded_versions_are_those_importlib_reports() -> None:
    recorded = package_versions()
    for name in _VERSIONED:
        try:
            expected = metadata.version(name)
        except metadata.PackageNotFoundError:
            expected = "absent"
        assert recorded[name] == expected, name
    assert recorded["numpy"] == np.__version__
