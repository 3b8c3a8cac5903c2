"""Synthetic detector tables with a known jam: a kinematic-wave queue growing upstream.

A bottleneck at ``bottleneck_m`` starts a queue at ``onset_min``; its tail moves upstream
at ``front_speed_km_h``, so a detector at x <= bottleneck jams at
``onset_min + (bottleneck_m - x) / front_speed``. An interval that the front crosses
mixes free and jammed traffic in proportion to the time spent in each. Used by the tests
(and handy for trying the report without running a model).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from mchca.record.detectors import DETECTOR_COLUMNS
from mchca.record.run import RunMetadata, RunRecord, SpaceTime

if TYPE_CHECKING:
    from collections.abc import Mapping
    from pathlib import Path

FREE_DENSITY = 10.0
"""Free-flow density of the synthetic road (veh/km/lane)."""
FREE_SPEED = 110.0
"""Free-flow speed (km/h)."""
JAM_DENSITY = 80.0
"""Density inside the queue (veh/km/lane)."""
JAM_SPEED = 12.0
"""Speed inside the queue (km/h)."""


def jam_onset_min(
    position_m: float, *, bottleneck_m: float, onset_min: float, front_speed_km_h: float
) -> float:
    """When the queue tail reaches ``position_m`` (min); inf downstream of the bottleneck."""
    if position_m > bottleneck_m:
        return float("inf")
    return onset_min + (bottleneck_m - position_m) / (front_speed_km_h * 1000.0 / 60.0)


def queue_table(
    positions_m: Mapping[str, float],
    *,
    bottleneck_m: float,
    onset_min: float,
    front_speed_km_h: float,
    duration_min: float = 360.0,
    interval_min: float = 5.0,
    lanes: int = 3,
    dissolve_min: float | None = None,
    noise: float = 0.0,
    seed: int = 0,
    reach_m: float | None = None,
) -> pd.DataFrame:
    """Build a detector table (``DETECTOR_COLUMNS``) with a queue; ``reach_m`` caps it.

    ``dissolve_min`` clears the whole queue at once; ``noise`` adds relative Gaussian noise.
    """
    rng = np.random.default_rng(seed)
    starts = np.arange(0.0, duration_min, interval_min)
    rows: list[dict[str, Any]] = []
    for detector, position in positions_m.items():
        onset = jam_onset_min(
            position,
            bottleneck_m=bottleneck_m,
            onset_min=onset_min,
            front_speed_km_h=front_speed_km_h,
        )
        if reach_m is not None and position < reach_m:
            onset = float("inf")
        end = dissolve_min if dissolve_min is not None else float("inf")
        for t0 in starts:
            t1 = t0 + interval_min
            jammed = max(0.0, min(t1, end) - max(t0, onset)) / interval_min
            density = (1 - jammed) * FREE_DENSITY + jammed * JAM_DENSITY
            flow_per_lane = (1 - jammed) * FREE_DENSITY * FREE_SPEED + jammed * (
                JAM_DENSITY * JAM_SPEED
            )
            if noise:
                density *= 1 + noise * rng.standard_normal()
                flow_per_lane *= 1 + noise * rng.standard_normal()
            rows.append(
                {
                    "detector": detector,
                    "position_m": position,
                    "t_start_min": t0,
                    "t_end_min": t1,
                    "density_veh_km_lane": density,
                    "flow_veh_h": flow_per_lane * lanes,
                    "speed_km_h": flow_per_lane / density,
                }
            )
    return pd.DataFrame(rows, columns=list(DETECTOR_COLUMNS))


def synthetic_record(
    table: pd.DataFrame,
    *,
    source: str,
    topology: Mapping[str, Any] | None = None,
    seed: int = 1,
    options: Mapping[str, Any] | None = None,
) -> RunRecord:
    """A run record of a synthetic table, named ``source`` as if a model had produced it.

    Its metadata say ``synthetic: true`` and carry no vehicle counters. The space-time grid
    is the detector table repeated over 1-min intervals and 100 m bins (nearest detector
    downstream), enough for figures.
    """
    metadata = RunMetadata(
        source=source,
        seed=seed,
        options=dict(options or {}),
        topology_name="synthetic",
        topology_sha256="synthetic",
        topology=dict(topology) if topology is not None else None,
        versions={},
        sim_seconds=float(table["t_end_min"].max()) * 60.0,
        wall_seconds=0.0,
        extras={"synthetic": True},
    )
    positions = np.sort(table["position_m"].unique())
    bins = np.arange(0.0, float(positions.max()) + 100.0, 100.0)
    t = np.arange(0.0, float(table["t_end_min"].max()), 1.0)
    pivot = table.pivot_table(index="t_start_min", columns="position_m", values="speed_km_h")
    rows = np.clip(np.searchsorted(pivot.index.to_numpy(), t, side="right") - 1, 0, None)
    cols = np.clip(np.searchsorted(positions, bins), 0, positions.size - 1)
    speed = pivot.to_numpy(dtype=float)[rows][:, cols]
    density = np.where(speed < FREE_SPEED / 2, JAM_DENSITY, FREE_DENSITY)
    grid = SpaceTime(position_m=bins, t_start_min=t, density_veh_km_lane=density, speed_km_h=speed)
    return RunRecord(table, metadata, grid)


def write_run_dir(
    out_dir: Path,
    table: pd.DataFrame,
    *,
    source: str,
    topology: Mapping[str, Any] | None = None,
    seed: int = 1,
    options: Mapping[str, Any] | None = None,
) -> Path:
    """Write :func:`synthetic_record` into ``out_dir`` (replacing it), as ``mchca run`` would."""
    record = synthetic_record(table, source=source, topology=topology, seed=seed, options=options)
    return record.write(out_dir, replace=True)


def lwr_queue_table(
    positions_m: Mapping[str, float],
    *,
    bottleneck_m: float,
    onset_min: float,
    end_min: float,
    arriving: tuple[float, float],
    queued: tuple[float, float],
    discharge: tuple[float, float],
    duration_min: float = 120.0,
    interval_min: float = 1.0,
    lanes: int = 2,
) -> pd.DataFrame:
    """A detector table of a temporary bottleneck whose fronts obey shock-wave theory.

    States are (flow veh/h/lane, density veh/km/lane). From ``onset_min`` a queue in the
    ``queued`` state grows upstream of ``bottleneck_m`` into ``arriving`` traffic at
    (q_a - q_q) / (k_q - k_a) km/h; at ``end_min`` the bottleneck goes and ``discharge``
    traffic eats the queue from its head at (q_d - q_q) / (k_q - k_d) km/h upstream. A
    detector averages the states over each interval (flow and density by time), so the
    exact front speeds are known for the tests.
    """
    (qa, ka), (qq, kq), (qd, kd) = arriving, queued, discharge
    tail_km_h = (qa - qq) / (kq - ka)
    recovery_km_h = (qd - qq) / (kq - kd)
    rows: list[dict[str, Any]] = []
    starts = np.arange(0.0, duration_min, interval_min)
    for detector, position in positions_m.items():
        km = (bottleneck_m - position) / 1000.0
        t_tail = onset_min + 60.0 * km / tail_km_h if km >= 0 else float("inf")
        t_recovery = end_min + 60.0 * km / recovery_km_h if km >= 0 else float("inf")
        if t_recovery <= t_tail:  # the recovery wave caught the tail before it got here
            t_tail = t_recovery = float("inf")
        for t0 in starts:
            t1 = t0 + interval_min
            in_queue = max(0.0, min(t1, t_recovery) - max(t0, t_tail)) / interval_min
            in_discharge = max(0.0, t1 - max(t0, t_recovery)) / interval_min
            in_arriving = 1.0 - in_queue - in_discharge
            flow = in_arriving * qa + in_queue * qq + in_discharge * qd
            density = in_arriving * ka + in_queue * kq + in_discharge * kd
            rows.append(
                {
                    "detector": detector,
                    "position_m": position,
                    "t_start_min": t0,
                    "t_end_min": t1,
                    "density_veh_km_lane": density,
                    "flow_veh_h": flow * lanes,
                    "speed_km_h": flow / density,
                }
            )
    return pd.DataFrame(rows, columns=list(DETECTOR_COLUMNS))
