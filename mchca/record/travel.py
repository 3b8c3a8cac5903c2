"""Travel time, delay and queues of one run: the same code for the CA and the SUMO twin.

Both models hand over one table of vehicles (:data:`TRIP_COLUMNS`): where and when each
entered, when it left (NaN while it is still on the road at the end) and where. Times are
minutes from the start of the first demand period (negative: during the warm-up).

*Free-flow travel time* is the time a vehicle of its type needs from its entry point to its
exit point at its top speed, capped by each section's speed limit (toll service not
included: waiting at the booths is delay). Entry and exit points sit at the ramps'
``position_m`` (the entrance at 0, the end of the road at ``road.length_m``).
*Delay* = travel time - free-flow travel time.

A *queue* is a run of neighbouring 100 m bins of the space-time grid that are jammed by
:data:`QUEUE_JAM` (speed below 40 km/h or density above 40 veh/km/lane; an empty bin is free);
the *longest queue* is the longest such run over the whole schedule (km), and the *jam
duration* counts the minutes in which some queue is at least :data:`QUEUE_MIN_KM` long (so
the few slow bins of a toll plaza alone do not count as a jam).

Run-level figures count the vehicles that entered during the schedule (``entry_min >= 0``);
vehicles still on the road at the end are counted and reported apart, with their time on the
road so far.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np

from mchca import units
from mchca.errors import OptionError
from mchca.record.codec import TABLE_FLOAT_FORMAT, read_csv_file, write_csv
from mchca.record.jams import JamCriteria, jammed_intervals

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    import numpy.typing as npt
    import pandas as pd

    from mchca.topology.schema import Topology

    FloatArray = npt.NDArray[np.float64]
    IntArray = npt.NDArray[np.int64]
    Trips: TypeAlias = pd.DataFrame | Mapping[str, np.ndarray]
    """A trip table: a DataFrame, or its columns as arrays by name (the CA's, unwritten)."""

TRAVEL_COLUMNS = ("vehicle", "type", "entry", "entry_min", "exit_min", "travel_time_min")
"""Columns of every ``travel_times.csv``, in order (then ``exit``: where the vehicle left)."""

TRIP_COLUMNS = (*TRAVEL_COLUMNS, "exit")
"""Columns of the trip table both models hand to :func:`travel_metrics`."""

TRAVEL_CSV = "travel_times.csv"
"""The per-vehicle table of a run directory: one row for every vehicle that left."""

ENTRANCE = "entrance"
"""Entry point of the vehicles that enter at the start of the road."""
ROAD_END = "end"
"""Exit point of the vehicles that leave at the end of the road (through the toll)."""
VEHICLE_TYPES = ("fast", "slow")
"""Type names, in the kernel's order (type 0 = fast)."""

QUEUE_JAM = JamCriteria(
    speed_below_km_h=40.0, density_above_veh_km_lane=40.0, rule="speed_or_density"
)
"""When a bin of the space-time grid is jammed, for the run's queue figures: speed or
density, so a dense bin still moving at 40 km/h or more counts (its ``min_intervals`` is
not used: each interval is measured on its own)."""
QUEUE_MIN_KM = 0.5
"""A minute counts towards the jam duration when some queue is at least this long (km)."""


def entry_points_m(topology: Topology) -> dict[str, float]:
    """Entry point name -> position (m): the entrance and each on-ramp."""
    return {ENTRANCE: 0.0, **{ramp.id: ramp.position_m for ramp in topology.on_ramps}}


def exit_points_m(topology: Topology) -> dict[str, float]:
    """Exit point name -> position (m): each off-ramp and the end of the road."""
    return {
        **{ramp.id: ramp.position_m for ramp in topology.off_ramps},
        ROAD_END: topology.road.length_m,
    }


def free_flow_min(topology: Topology, vehicle_type: str, start_m: float, end_m: float) -> float:
    """Minutes a vehicle of ``vehicle_type`` needs from ``start_m`` to ``end_m`` unhindered.

    At the type's top speed, capped by each section's speed limit; both in the CA's whole
    cells per step (the SUMO twin's speeds are the same, by construction).
    """
    vmax = getattr(topology.vehicles, vehicle_type).vmax_km_h
    seconds = 0.0
    for section in topology.sections:
        low, high = max(start_m, section.start_m), min(end_m, section.end_m)
        if high <= low:
            continue
        limit = section.speed_limit_km_h if section.speed_limit_km_h is not None else math.inf
        cells = units.km_h_to_cells_per_step(min(vmax, limit))
        seconds += (high - low) / units.cells_per_step_to_m_s(max(cells, 1))
    return seconds / 60.0


def free_flow_table(topology: Topology) -> dict[tuple[str, str, str], float]:
    """Free-flow travel time (min) of every (type, entry, exit) with exit after entry."""
    table: dict[tuple[str, str, str], float] = {}
    for vehicle_type in VEHICLE_TYPES:
        for entry, start in entry_points_m(topology).items():
            for exit_point, end in exit_points_m(topology).items():
                if end > start:
                    table[vehicle_type, entry, exit_point] = free_flow_min(
                        topology, vehicle_type, start, end
                    )
    return table


def check_trips(trips: Trips, where: str) -> None:
    """Refuse a trip table without :data:`TRIP_COLUMNS` (``where`` names it)."""
    missing = [c for c in TRIP_COLUMNS if c not in trips]
    if missing:
        msg = f"{where}: the trip table lacks column(s) {', '.join(missing)}"
        raise OptionError(msg)


def delays_min(trips: pd.DataFrame, topology: Topology) -> pd.Series:
    """Delay of each vehicle that left (min): travel time less its free-flow travel time.

    NaN for a vehicle still on the road, or whose (type, entry, exit) has no free-flow
    time (an exit upstream of the entry).
    """
    import pandas as pd  # noqa: PLC0415 - a run's own figures need no pandas

    return pd.Series(_delays(trips, topology), index=trips.index, name="delay_min")


def _floats(trips: Trips, column: str) -> FloatArray:
    values: FloatArray = np.asarray(trips[column], dtype=np.float64)
    return values


def _delays(trips: Trips, topology: Topology) -> FloatArray:
    """:func:`delays_min`'s values, of a DataFrame or of columns."""
    check_trips(trips, "delays")
    table = free_flow_table(topology)
    # as lists: iterating the columns themselves boxes every cell (0.4 s of a default run)
    keys = zip(trips["type"].tolist(), trips["entry"].tolist(), trips["exit"].tolist(), strict=True)
    free = np.array([table.get(key, math.nan) for key in keys], dtype=float)
    exited = np.isfinite(_floats(trips, "exit_min"))
    delay: FloatArray = np.where(exited, _floats(trips, "travel_time_min") - free, np.nan)
    return delay


def queue_lengths_km(
    position_m: FloatArray, density_veh_km_lane: FloatArray, speed_km_h: FloatArray
) -> FloatArray:
    """The longest queue (km) in each interval of a space-time grid (``[t, bin]`` arrays)."""
    jammed = jammed_intervals(density_veh_km_lane, speed_km_h, QUEUE_JAM)
    bin_km = float(np.diff(position_m).min()) / 1000.0 if position_m.size > 1 else 0.1
    longest = np.zeros(jammed.shape[0])
    run = np.zeros(jammed.shape[0])
    for column in range(jammed.shape[1]):  # a loop over 100 m bins, not over vehicles
        run = np.where(jammed[:, column], run + 1.0, 0.0)
        longest = np.maximum(longest, run)
    result: FloatArray = longest * bin_km
    return result


def queue_metrics(spacetime: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Longest queue (km) and jam duration (min) of a space-time grid (``spacetime.npz``)."""
    times = np.asarray(spacetime["t_start_min"], dtype=float)
    lengths = queue_lengths_km(
        np.asarray(spacetime["position_m"], dtype=float),
        np.asarray(spacetime["density_veh_km_lane"], dtype=float),
        np.asarray(spacetime["speed_km_h"], dtype=float),
    )
    step = float(np.diff(times).min()) if times.size > 1 else 1.0
    return {
        "longest_queue_km": float(lengths.max()) if lengths.size else 0.0,
        "jam_duration_min": float((lengths >= QUEUE_MIN_KM - 1e-9).sum()) * step,
    }


def _period_rows(trips: Trips, delay: FloatArray, topology: Topology) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    start = 0.0
    entry = _floats(trips, "entry_min")
    left = np.isfinite(_floats(trips, "exit_min"))
    travel_times = _floats(trips, "travel_time_min")
    for index, period in enumerate(topology.demand.periods, start=1):
        end = start + period.duration_min
        inside = (entry >= start) & (entry < end)
        exited = inside & left
        times = travel_times[exited]
        rows.append(
            {
                "period": index,
                "start_min": start,
                "end_min": end,
                "inflow_veh_h": period.inflow_veh_h,
                "entered": int(inside.sum()),
                "exited": int(exited.sum()),
                "mean_travel_time_min": float(times.mean()) if times.size else math.nan,
                "p95_travel_time_min": float(np.percentile(times, 95)) if times.size else math.nan,
                "mean_delay_min": float(np.nanmean(delay[exited])) if times.size else math.nan,
            }
        )
        start = end
    return rows


def travel_metrics(trips: Trips, topology: Topology) -> dict[str, Any]:
    """Run-level travel figures of a trip table (:data:`TRIP_COLUMNS`; units in the names).

    Totals count the vehicles that entered during the schedule and left; those still on
    the road at the end (``exit_min`` NaN, ``travel_time_min`` their time so far) are
    reported apart.
    """
    check_trips(trips, "travel metrics")
    delay = _delays(trips, topology)
    entry = _floats(trips, "entry_min")
    exited = np.isfinite(_floats(trips, "exit_min"))
    scheduled = entry >= 0
    done = scheduled & exited
    on_road = ~exited
    times = _floats(trips, "travel_time_min")
    minutes_per_hour = 60.0
    return {
        "vehicles_exited": int(exited.sum()),
        "vehicles_counted": int(done.sum()),
        "entered_during_warmup_exited": int((~scheduled & exited).sum()),
        "total_travel_time_veh_h": float(times[done].sum()) / minutes_per_hour,
        "total_delay_veh_h": float(np.nansum(delay[done])) / minutes_per_hour,
        "mean_travel_time_min": float(times[done].mean()) if done.any() else math.nan,
        "p95_travel_time_min": float(np.percentile(times[done], 95)) if done.any() else math.nan,
        "still_on_road": int(on_road.sum()),
        "still_on_road_time_veh_h": float(times[on_road].sum()) / minutes_per_hour,
        "periods": _period_rows(trips, delay, topology),
    }


def run_metrics(
    trips: Trips | None, spacetime: Mapping[str, np.ndarray], topology: Topology
) -> dict[str, Any]:
    """Every run-level figure of ``run.json``: travel and delay (if ``trips``), queues."""
    metrics: dict[str, Any] = {}
    if trips is not None:
        metrics.update(travel_metrics(trips, topology))
    metrics.update(queue_metrics(spacetime))
    return metrics


def travel_times_table(trips: pd.DataFrame) -> pd.DataFrame:
    """``travel_times.csv``'s rows: one for every vehicle that left, by exit time."""
    import pandas as pd  # noqa: PLC0415 - a run's own figures need no pandas

    return pd.DataFrame(travel_times_columns(trips), columns=list(TRIP_COLUMNS))


def travel_times_columns(trips: Trips) -> dict[str, np.ndarray]:
    """:func:`travel_times_table`'s rows as columns (of a DataFrame or of columns).

    The vehicles that left, by exit time, then by vehicle id as text (the ids are
    distinct, so no two rows tie).
    """
    check_trips(trips, "travel times")
    exited = np.flatnonzero(np.isfinite(_floats(trips, "exit_min")))
    vehicle = np.asarray(trips["vehicle"])[exited]
    exit_min = _floats(trips, "exit_min")[exited]
    order = exited[np.lexsort((vehicle.astype(str), exit_min))]
    return {name: np.asarray(trips[name])[order] for name in TRIP_COLUMNS}


def write_travel_times(trips: pd.DataFrame, path: Path) -> None:
    """Write ``travel_times.csv`` (:func:`travel_times_table`) to ``path``."""
    write_csv(travel_times_table(trips), path, float_format=TABLE_FLOAT_FORMAT)


def read_travel_times(path: str | Path) -> pd.DataFrame:
    """Read a ``travel_times.csv``; a missing or malformed file is an :class:`OptionError`."""
    dtype = {"vehicle": str, "type": str, "entry": str, "exit": str}
    table = read_csv_file(path, "travel-time CSV", error=OptionError, dtype=dtype)
    check_trips(table, str(path))
    return table


def ca_trips(**arrays: Any) -> pd.DataFrame:  # noqa: ANN401 - ca_trip_columns' arguments
    """The CA's trip table: :func:`ca_trip_columns` (the same arguments) as a DataFrame."""
    import pandas as pd  # noqa: PLC0415 - a run's own figures need no pandas

    return pd.DataFrame(ca_trip_columns(**arrays), columns=list(TRIP_COLUMNS))


def ca_trip_columns(
    *,
    vehicle_type: IntArray,
    entry_point: IntArray,
    entry_step: IntArray,
    exit_point: IntArray,
    exit_step: IntArray,
    end_step: int,
    topology: Topology,
) -> dict[str, np.ndarray]:
    """The CA's trip table, as columns by name, from per-vehicle arrays indexed by vehicle id.

    What the kernel must expose, per vehicle id (a prototype, ``Simulation.trip_events``
    with :func:`ca_trips_from_events`, fills it): ``vehicle_type`` 0 fast / 1 slow;
    ``entry_point`` 0 the entrance, 1 + i on-ramp i; ``exit_point`` 0 the end of the road,
    1 + i off-ramp i (-1 while on the road); ``entry_step`` and ``exit_step`` in steps
    from the start of the first demand period (negative during the warm-up; ``exit_step``
    -1 while on the road); ``end_step`` the last step of the run. Ids never assigned
    have ``entry_point`` -1 and are skipped.
    """
    used = np.flatnonzero(np.asarray(entry_point) >= 0)
    entries: Sequence[str] = [ENTRANCE, *(r.id for r in topology.on_ramps)]
    exits: Sequence[str] = [ROAD_END, *(r.id for r in topology.off_ramps)]
    left = np.asarray(exit_point)[used] >= 0
    minutes_per_step = units.steps_to_min(1.0)
    entry_min = np.asarray(entry_step)[used] * minutes_per_step
    exit_min = np.where(left, np.asarray(exit_step)[used] * minutes_per_step, np.nan)
    end_min = units.steps_to_min(end_step)
    return {
        "vehicle": used.astype(str),
        "type": np.asarray(VEHICLE_TYPES, dtype=object)[np.asarray(vehicle_type)[used]],
        "entry": np.asarray(entries, dtype=object)[np.asarray(entry_point)[used]],
        "entry_min": entry_min,
        "exit_min": exit_min,
        "travel_time_min": np.where(left, exit_min, end_min) - entry_min,
        "exit": np.where(
            left, np.asarray(exits, dtype=object)[np.maximum(exit_point[used], 0)], ""
        ),
    }


def ca_trips_from_events(
    events: IntArray, *, schedule_start_step: int, end_step: int, topology: Topology
) -> pd.DataFrame:
    """The CA's trip table (:func:`ca_trip_columns_from_events` as a DataFrame)."""
    import pandas as pd  # noqa: PLC0415 - a run's own figures need no pandas

    columns = ca_trip_columns_from_events(
        events, schedule_start_step=schedule_start_step, end_step=end_step, topology=topology
    )
    return pd.DataFrame(columns, columns=list(TRIP_COLUMNS))


def ca_trip_columns_from_events(
    events: IntArray, *, schedule_start_step: int, end_step: int, topology: Topology
) -> dict[str, np.ndarray]:
    """The CA's trip columns from the kernel's trip events (``Simulation.trip_events()``).

    Rows (kind, id, step, point, type), kind 0 = entry, 1 = exit, as
    :data:`mchca.ca.kernel.TRIP_FIELDS` says; steps count from the first step of the run and
    become steps from the start of the schedule here (``schedule_start_step`` = the
    warm-up). ``end_step`` is the run's last step, counted the same way.
    """
    entries = events[events[:, 0] == 0]
    exits = events[events[:, 0] == 1]
    size = int(events[:, 1].max()) + 1 if events.size else 0
    vehicle_type = np.zeros(size, np.int64)
    entry_point = np.full(size, -1, np.int64)
    entry_step = np.zeros(size, np.int64)
    exit_point = np.full(size, -1, np.int64)
    exit_step = np.full(size, -1, np.int64)
    vehicle_type[entries[:, 1]] = entries[:, 4]
    entry_point[entries[:, 1]] = entries[:, 3]
    entry_step[entries[:, 1]] = entries[:, 2] - schedule_start_step
    exit_point[exits[:, 1]] = exits[:, 3]
    exit_step[exits[:, 1]] = exits[:, 2] - schedule_start_step
    return ca_trip_columns(
        vehicle_type=vehicle_type,
        entry_point=entry_point,
        entry_step=entry_step,
        exit_point=exit_point,
        exit_step=exit_step,
        end_step=end_step - schedule_start_step,
        topology=topology,
    )
