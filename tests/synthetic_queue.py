"""A synthetic 1-min space-time grid with one known queue, and sources built from it.

Free flow (20 veh/km/lane at 100 km/h) on 20 km of two-lane road; from ``START_MIN`` a
queue stands upstream of ``HEAD_M``: its tail grows upstream at ``TAIL_KM_H`` until
``GROWN_MIN``, then holds, and the whole queue clears at ``END_MIN``. Inside it (90
veh/km/lane) stop-and-go waves move upstream at ``WAVE_KM_H``: the speed swings between 10
and 30 km/h. Downstream of the head the queue discharges 18 veh/km/lane at 100 km/h, 10 %
below the 2000 veh/h/lane that passed before: a capacity drop of 10 %.

:func:`model_source` is a model run of it (the grid, detectors every 1 km);
:func:`observed_source` samples the grid at stations as observed data would come (a 1-min
table, 5-min aggregates, a clock, a station left out), the grid standing in for the
reconstruction.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from comparison.analysis.align import Source, check_table
from mchca import DETECTOR_COLUMNS, SpaceTime

BIN_M = 100.0
X = np.arange(200) * BIN_M
T = np.arange(240.0)
LANES = 2
HEAD_M = 15_000.0
START_MIN, GROWN_MIN, END_MIN = 60.0, 120.0, 180.0
WAVE_KM_H = 15.0
WAVE_PERIOD_MIN = 11.0
FREE = (20.0, 100.0)
QUEUE_DENSITY = 90.0
DISCHARGE = (18.0, 100.0)
TAIL_KM_H = (FREE[0] * FREE[1] - DISCHARGE[0] * DISCHARGE[1]) / (QUEUE_DENSITY - FREE[0])
"""The tail's speed by shock-wave theory: the queue carries the discharge (1800 veh/h/lane at
a mean 20 km/h) against 2000 veh/h/lane arriving: 200 / 70 = 2.9 km/h upstream."""
CLOCK_T0_MIN = 6 * 60.0
"""The observed clock: minute 0 is 06:00."""
DROP_PCT = 10.0


def tail_m(t_min: float) -> float:
    """Where the queue's tail stands at ``t_min`` (the upstream edge of its cells)."""
    grown = min(t_min, GROWN_MIN) - START_MIN + 1.0
    return HEAD_M - TAIL_KM_H * grown / 60.0 * 1000.0


def queue_grid() -> SpaceTime:
    """The grid (see the module's notes)."""
    density = np.full((T.size, X.size), FREE[0])
    speed = np.full((T.size, X.size), FREE[1])
    for i, t in enumerate(T):
        if not START_MIN <= t < END_MIN:
            continue
        inside = (tail_m(t) < X + BIN_M) & (X < HEAD_M)
        # upstream of the head a crest arrives later: the waves move upstream
        phase = 2 * np.pi * (t - (HEAD_M - X) / 1000.0 / WAVE_KM_H * 60.0) / WAVE_PERIOD_MIN
        speed[i, inside] = 20.0 + 10.0 * np.sin(phase[inside])
        density[i, inside] = QUEUE_DENSITY
        speed[i, X >= HEAD_M] = DISCHARGE[1]
        density[i, X >= HEAD_M] = DISCHARGE[0]
    return SpaceTime(position_m=X, t_start_min=T, density_veh_km_lane=density, speed_km_h=speed)


def _sample(grid: SpaceTime, stations: dict[str, float], every_min: float) -> pd.DataFrame:
    """A detector table of the grid at ``stations``, averaged over ``every_min``."""
    rows = []
    for name, position in stations.items():
        column = int(position // BIN_M)
        k = grid.density_veh_km_lane[:, column]
        q = k * grid.speed_km_h[:, column] * LANES
        for start in np.arange(0.0, T.size, every_min):
            sl = slice(int(start), int(start + every_min))
            density, flow = float(k[sl].mean()), float(q[sl].mean())
            rows.append(
                {
                    "detector": name,
                    "position_m": position,
                    "t_start_min": start,
                    "t_end_min": start + every_min,
                    "density_veh_km_lane": density,
                    "flow_veh_h": flow,
                    "speed_km_h": flow / LANES / density,
                }
            )
    return pd.DataFrame(rows, columns=list(DETECTOR_COLUMNS))


STATIONS = {f"S{i:02d}": 550.0 + 1000.0 * i for i in range(20)}
"""Stations every 1 km, each inside a bin (m)."""


def model_source(name: str = "ca", interval_min: float = 5.0) -> Source:
    """A model run of the queue: its 1-min grid and detector table, no topology."""
    grid = queue_grid()
    table = check_table(_sample(grid, STATIONS, interval_min), name)
    return Source(name, table, run={"source": name, "seed": 1}, spacetime=grid)


def observed_source(name: str = "observed") -> Source:
    """Observed-like data of the queue: 1-min and 5-min tables, a clock, one station left out."""
    grid = queue_grid()
    return Source(
        name,
        check_table(_sample(grid, STATIONS, 5.0), name),
        spacetime=grid,
        origin="observed: synthetic loop detectors sampled from a model grid",
        fine=check_table(_sample(grid, STATIONS, 1.0), name),
        left_out={"S99": "no samples on this day"},
        clock_t0_min=CLOCK_T0_MIN,
    )
