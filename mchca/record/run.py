"""The run record: what one run directory holds, written and read in one place.

Every producer (the CA, the SUMO twin, synthetic tables) builds a :class:`RunRecord` and
calls :meth:`RunRecord.write`; every consumer (plots, the comparison, ensembles) calls
:func:`read_run`. A run directory holds:

- ``detectors.csv``: exactly :data:`DETECTOR_COLUMNS` (speed blank where no vehicle passed);
- ``spacetime.npz``: the :class:`SpaceTime` grid (optional);
- ``run.json``: the :class:`RunMetadata` (the keys every producer shares, then each
  producer's extras), the record's format version and the SHA-256 of every file above, so a
  damaged or partial directory is refused on reading instead of half-read;
- extra tables a producer adds (``tables``: name -> DataFrame, e.g. ``travel_times.csv``),
  written as CSV with their checksums in ``run.json`` and read back by :func:`read_run`;
- attachments a producer adds (SUMO's input and output files in ``sumo/``).

Writing is staged (:func:`mchca.record.staging.publish_dir`): the directory appears whole or not
at all, and an existing one is replaced whole only when asked.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import numpy.typing as npt

from mchca.errors import MchcaError, RunDirError
from mchca.record.codec import TABLE_FLOAT_FORMAT, read_csv_file, write_csv, write_json
from mchca.record.detectors import (
    DETECTOR_COLUMNS,
    check_detector_table,
    read_detectors_csv,
    write_detectors_csv,
)
from mchca.record.names import DETECTORS_FILE, METADATA_FILE, SPACETIME_FILE
from mchca.record.staging import publish_dir
from mchca.topology.load import topology_from_dict
from mchca.units import SPACETIME_BIN_M

if TYPE_CHECKING:
    from collections.abc import Iterator

    import pandas as pd

    from mchca.record.codec import Table
    from mchca.topology.schema import Topology

FloatArray = npt.NDArray[np.floating[Any]]

RECORD_VERSION: Final = 1
"""Format version of a run directory, stored in ``run.json`` as ``record_version``."""

_SPACETIME_REQUIRED = ("position_m", "t_start_min", "density_veh_km_lane", "speed_km_h")
_SPACETIME_LANES = ("lane_density_veh_km", "lane_speed_km_h")


@dataclass(frozen=True)
class SpaceTime:
    """Density and speed on a grid of time intervals x road bins.

    ``density_veh_km_lane[t, x]`` and ``speed_km_h[t, x]`` (NaN where empty) over interval
    starts ``t_start_min`` (min from the start of the first demand period) and bin starts
    ``position_m`` (m from the entrance). The CA adds the same per lane
    (``lane_*[lane, t, x]``; NaN where the lane does not exist); SUMO does not.
    """

    position_m: FloatArray
    t_start_min: FloatArray
    density_veh_km_lane: FloatArray
    speed_km_h: FloatArray
    lane_density_veh_km: FloatArray | None = None
    lane_speed_km_h: FloatArray | None = None

    def __post_init__(self) -> None:
        """Refuse grids whose arrays disagree in shape."""
        shape = (self.t_start_min.size, self.position_m.size)
        for name in ("density_veh_km_lane", "speed_km_h"):
            if getattr(self, name).shape != shape:
                msg = f"{name} has shape {getattr(self, name).shape}, expected {shape}"
                raise ValueError(msg)

    @property
    def t_step_min(self) -> float:
        """Interval length (min); 1 for a single interval."""
        return _step(self.t_start_min, 1.0)

    @property
    def bin_m(self) -> float:
        """Bin length (m); the recorded runs' own for a single bin."""
        return _step(self.position_m, SPACETIME_BIN_M)

    def arrays(self) -> dict[str, FloatArray]:
        """The arrays by name, as stored in ``spacetime.npz`` (absent lane arrays left out)."""
        out = {name: getattr(self, name) for name in _SPACETIME_REQUIRED}
        for name in _SPACETIME_LANES:
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        return out

    @classmethod
    def from_detectors(cls, table: pd.DataFrame) -> SpaceTime:
        """A coarse grid from a detector table: one bin per detector, one row per interval."""
        grids = [
            table.pivot_table(index="t_start_min", columns="position_m", values=q, dropna=False)
            for q in ("density_veh_km_lane", "speed_km_h")
        ]
        return cls(
            position_m=grids[0].columns.to_numpy(dtype=float),
            t_start_min=grids[0].index.to_numpy(dtype=float),
            density_veh_km_lane=grids[0].to_numpy(dtype=float),
            speed_km_h=grids[1].to_numpy(dtype=float),
        )


def _step(values: FloatArray, default: float) -> float:
    return float(np.median(np.diff(values))) if values.size > 1 else default


@dataclass(frozen=True)
class RunMetadata(Mapping[str, Any]):
    """What ``run.json`` says of a run: the keys every producer writes, then its extras.

    Typed attributes for the shared keys; read-only mapping access (``meta["seed"]``,
    ``meta.get("teleports")``) by ``run.json`` name for both. Counters are whole vehicles;
    a synthetic record has none of them (None).
    """

    source: str
    """``ca``, ``sumo`` or ``synthetic``."""
    seed: int | None
    """The one seed that drove every random draw (None: a caller-supplied Generator)."""
    options: dict[str, Any]
    """The options the run was asked for (file, overrides, model choices), verbatim."""
    topology_name: str
    topology_sha256: str
    """SHA-256 of the validated topology (``Topology.sha256``); ``synthetic`` for tables."""
    topology: dict[str, Any] | None
    """The validated topology itself, so a run directory is self-describing."""
    versions: dict[str, str]
    """Python's and every dependency's version."""
    sim_seconds: float
    """Simulated time including the warm-up (s)."""
    wall_seconds: float
    """Wall-clock time of the whole run (s)."""
    vehicle_updates: int | None = None
    """Vehicle-steps simulated (one vehicle advanced by one step)."""
    warmup_steps: int | None = None
    """Steps simulated before the schedule's time 0."""
    inserted: int | None = None
    """Vehicles put on the road (entrance and on-ramps, warm-up included)."""
    exited: int | None = None
    """Vehicles that left (road end and off-ramps)."""
    present_at_end: int | None = None
    """Vehicles on the road when the run ended (inserted = exited + present_at_end)."""
    inserted_entrance: int | None = None
    inserted_on_ramps: int | None = None
    inserted_during_warmup: int | None = None
    exited_end: int | None = None
    exited_off_ramps: int | None = None
    backlog_at_end: int | None = None
    """Vehicles waiting to enter (entrance and on-ramp queues) when the run ended."""
    dropped: int | None = None
    """Vehicles refused entry (``blocked_inflow = "drop"``)."""
    toll_outflow_veh_h: float | None = None
    """Measured saturated outflow of the toll plaza (veh/h); None without a toll or queue."""
    extras: dict[str, Any] = field(default_factory=dict)
    """The producer's own keys (``run.json`` keeps them at top level)."""

    @property
    def vehicle_updates_per_s(self) -> float | None:
        """Vehicle-updates per wall-clock second of the whole run."""
        if self.vehicle_updates is None or self.wall_seconds <= 0:
            return None
        return self.vehicle_updates / self.wall_seconds

    def to_dict(self) -> dict[str, Any]:
        """``run.json``'s content: common keys first, then the extras, flat."""
        common = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extras"}
        clash = sorted(set(common) & set(self.extras))
        if clash:
            msg = f"extras repeat common metadata keys: {', '.join(clash)}"
            raise ValueError(msg)
        return {**common, "vehicle_updates_per_s": self.vehicle_updates_per_s, **self.extras}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str) -> RunMetadata:
        """Parse ``run.json``'s content; a missing or mistyped common key is a RunDirError."""
        names = [f.name for f in fields(cls) if f.name != "extras"]
        required = ("source", "options", "topology_name", "topology_sha256", "versions")
        missing = [k for k in required if k not in data]
        if missing:
            msg = f"{where}: missing key(s) {', '.join(missing)}; not a run record"
            raise RunDirError(msg)
        values: dict[str, Any] = {k: data.get(k) for k in names}
        values["sim_seconds"] = float(values["sim_seconds"] or 0.0)
        values["wall_seconds"] = float(values["wall_seconds"] or 0.0)
        skipped = {*names, "vehicle_updates_per_s", "record_version", "files"}
        extras = {k: v for k, v in data.items() if k not in skipped}
        return cls(**values, extras=extras)

    def __iter__(self) -> Iterator[str]:
        """``run.json``'s keys, common first."""
        return iter(self.to_dict())

    def __len__(self) -> int:
        """How many keys ``run.json`` has (without its format keys)."""
        return len(self.to_dict())

    def __getitem__(self, key: str) -> Any:  # noqa: ANN401 - JSON value
        """A common key or an extra, by its ``run.json`` name."""
        if key in self.extras:
            return self.extras[key]
        if key not in self.common_keys():
            raise KeyError(key)
        return getattr(self, key)

    @classmethod
    def common_keys(cls) -> tuple[str, ...]:
        """The keys every producer writes, in ``run.json`` order."""
        return (*(f.name for f in fields(cls) if f.name != "extras"), "vehicle_updates_per_s")


@dataclass(frozen=True)
class RunRecord:
    """One run: its detector table, its space-time grid, its metadata and extra tables.

    ``tables`` maps a CSV file name (``travel_times.csv``) to the table written there.
    """

    detectors: pd.DataFrame
    metadata: RunMetadata
    spacetime: SpaceTime | None = None
    tables: Mapping[str, pd.DataFrame] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Refuse a detector table that breaks the column contract, or a clashing table name."""
        _check_tables(self.detectors, self.tables)

    def topology(self) -> Topology | None:
        """The topology the run used, from its metadata (None if absent or not valid now)."""
        if not isinstance(self.metadata.topology, dict):
            return None
        try:
            return topology_from_dict(self.metadata.topology, "<run.json topology>")
        except MchcaError:
            return None

    def write(
        self,
        out_dir: str | Path,
        *,
        replace: bool = False,
        attachments: Mapping[str, Path] | None = None,
    ) -> Path:
        """Write the record into ``out_dir``, staged; returns the directory.

        ``attachments`` (name -> file or directory) are moved in under their names.
        ``out_dir`` must not exist or be empty unless ``replace``; then it is replaced
        whole, never merged with what was there.
        """
        return _write_record(self, out_dir, replace=replace, attachments=attachments)


@dataclass(frozen=True)
class ColumnRecord:
    """A run record whose tables are columns by name (arrays or lists), not DataFrames.

    What the CA builds: :meth:`write` writes the directory :meth:`to_record` would, byte
    for byte, without loading pandas (a quarter of a second of ``mchca run``);
    :meth:`to_record` makes the :class:`RunRecord` (each table ``pd.DataFrame(columns)``).
    """

    detectors: Mapping[str, Any]
    metadata: RunMetadata
    spacetime: SpaceTime | None = None
    tables: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    spacetime_npz: Future[bytes] | None = field(default=None, compare=False, repr=False)
    """The grid's ``spacetime.npz`` bytes, being encoded (:func:`encode_npz_soon`), or None:
    :meth:`write` then encodes them itself."""

    def __post_init__(self) -> None:
        """Refuse what :class:`RunRecord` refuses."""
        _check_tables(self.detectors, self.tables)

    def to_record(self) -> RunRecord:
        """The same record with DataFrames."""
        import pandas as pd  # noqa: PLC0415 - only a record in memory needs pandas

        tables = {name: pd.DataFrame(dict(columns)) for name, columns in self.tables.items()}
        return RunRecord(pd.DataFrame(dict(self.detectors)), self.metadata, self.spacetime, tables)

    def write(self, out_dir: str | Path, *, replace: bool = False) -> Path:
        """:meth:`RunRecord.write`, from the columns."""
        return _write_record(self, out_dir, replace=replace)


def _check_tables(detectors: Table, tables: Mapping[str, Table]) -> None:
    check_detector_table(detectors, "detector table")
    for name in tables:
        if not name.endswith(".csv") or "/" in name or name == DETECTORS_FILE:
            msg = f"extra table {name!r}: must be a .csv file name other than {DETECTORS_FILE}"
            raise ValueError(msg)


def _write_record(
    record: RunRecord | ColumnRecord,
    out_dir: str | Path,
    *,
    replace: bool,
    attachments: Mapping[str, Path] | None = None,
) -> Path:
    with publish_dir(out_dir, replace=replace) as staging:
        for name, path in (attachments or {}).items():
            Path(path).replace(staging / name)
        # spacetime.npz is compressed beside the CSVs: zlib lets go of the interpreter
        # while it works, so where a second core is free the CSVs (0.13 s a default run)
        # are written during its 0.28 s
        grid = record.spacetime_npz if isinstance(record, ColumnRecord) else None
        if grid is None and record.spacetime is not None:
            grid = encode_npz_soon(record.spacetime.arrays())
        write_detectors_csv(record.detectors, staging / DETECTORS_FILE)
        for name, table in record.tables.items():
            write_csv(table, staging / name, float_format=TABLE_FLOAT_FORMAT)
        if grid is not None:
            (staging / SPACETIME_FILE).write_bytes(grid.result())  # its error raised here
        digests = {DETECTORS_FILE: _sha256(staging / DETECTORS_FILE)}
        if record.spacetime is not None:
            digests[SPACETIME_FILE] = _sha256(staging / SPACETIME_FILE)
        for name in record.tables:
            digests[name] = _sha256(staging / name)
        content = {"record_version": RECORD_VERSION, **record.metadata.to_dict()}
        content["files"] = digests
        write_json(staging / METADATA_FILE, content)
    return Path(out_dir)


NPZ_COMPRESSLEVEL = 1
"""zlib level of ``spacetime.npz``: 0.29 s and 5.9 MB for the default study's grids, against
0.92 s and 4.9 MB at numpy's default (6); the arrays are the same."""


def encode_npz(arrays: Mapping[str, np.ndarray]) -> bytes:
    """``np.savez_compressed``'s bytes at :data:`NPZ_COMPRESSLEVEL` (``np.load`` reads them)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED, compresslevel=NPZ_COMPRESSLEVEL) as z:
        for name, array in arrays.items():
            with z.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)
    return buffer.getvalue()


_ENCODER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mchca-npz")


def encode_npz_soon(arrays: Mapping[str, np.ndarray]) -> Future[bytes]:
    """:func:`encode_npz` in a background thread: its result when it is needed.

    zlib lets go of the interpreter while it compresses (0.28 s for the default study's
    grids), so where a second core is free the work that follows (a run's trip table and
    CSVs, 0.3 s) goes on meanwhile. The arrays must not change until it is done.
    """
    return _ENCODER.submit(encode_npz, arrays)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def is_run_dir(path: Path) -> bool:
    """Whether ``path`` looks like a run directory (it has a ``run.json``)."""
    return (path / METADATA_FILE).is_file()


def read_run(run_dir: str | Path, *, lanes: bool = True, tables: bool = True) -> RunRecord:
    """Read a run directory; a missing, damaged or partial one is a one-line RunDirError.

    ``lanes`` False leaves the space-time grid's per-lane arrays unread (most of the
    file: 14 lanes on the default study's plaza), ``tables`` False the extra tables
    (``travel_times.csv``), for readers that need neither; every file's checksum is
    checked all the same.
    """
    directory = Path(run_dir)
    if not directory.is_dir():
        msg = f"{directory}: not a run directory (no such directory)"
        raise RunDirError(msg)
    meta_path = directory / METADATA_FILE
    try:
        data = json.loads(meta_path.read_text("utf-8"))
    except FileNotFoundError:
        msg = f"{meta_path}: missing; {directory} is not a complete run directory"
        raise RunDirError(msg) from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        msg = f"{meta_path}: damaged ({err}); run the study again"
        raise RunDirError(msg) from None
    if not isinstance(data, dict) or data.get("record_version") != RECORD_VERSION:
        found = data.get("record_version") if isinstance(data, dict) else None
        msg = (
            f"{meta_path}: record_version {found!r}, expected {RECORD_VERSION}; "
            "written by another version of mchca or damaged: run the study again"
        )
        raise RunDirError(msg)
    digests = data.get("files")
    if not isinstance(digests, dict) or DETECTORS_FILE not in digests:
        msg = f"{meta_path}: files: no checksum of {DETECTORS_FILE}; run the study again"
        raise RunDirError(msg)
    for name, digest in digests.items():
        path = directory / str(name)
        if not path.is_file():
            msg = f"{path}: missing; the run directory is incomplete: run the study again"
            raise RunDirError(msg)
        if _sha256(path) != digest:
            msg = f"{path}: damaged (its checksum differs from run.json's); run the study again"
            raise RunDirError(msg)
    metadata = RunMetadata.from_dict(data, str(meta_path))
    detectors = read_detectors_csv(directory / DETECTORS_FILE)
    spacetime = None
    if SPACETIME_FILE in digests:
        spacetime = read_spacetime(directory / SPACETIME_FILE, lanes=lanes)
    extra = {
        str(name): read_csv_file(directory / str(name), "run table (CSV)")
        for name in digests
        if tables and str(name).endswith(".csv") and name != DETECTORS_FILE
    }
    return RunRecord(detectors, metadata, spacetime, extra)


def read_spacetime(path: Path, *, lanes: bool = True) -> SpaceTime:
    """Read a ``spacetime.npz`` (without its per-lane arrays unless ``lanes``).

    A damaged one is a RunDirError naming it.
    """
    try:
        with np.load(path) as data:
            names = [k for k in data.files if lanes or k in _SPACETIME_REQUIRED]
            arrays = {k: np.asarray(data[k], dtype=float) for k in names}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        msg = f"{path}: damaged or not a space-time file ({err}); run the study again"
        raise RunDirError(msg) from None
    missing = [k for k in _SPACETIME_REQUIRED if k not in arrays]
    if missing:
        msg = f"{path}: missing array(s) {', '.join(missing)}; run the study again"
        raise RunDirError(msg)
    try:
        return SpaceTime(**{k: arrays.get(k) for k in (*_SPACETIME_REQUIRED, *_SPACETIME_LANES)})  # type: ignore[arg-type]
    except ValueError as err:
        msg = f"{path}: {err}; run the study again"
        raise RunDirError(msg) from None


__all__ = [
    "DETECTOR_COLUMNS",
    "RECORD_VERSION",
    "RunMetadata",
    "RunRecord",
    "SpaceTime",
    "is_run_dir",
    "read_run",
    "read_spacetime",
]
