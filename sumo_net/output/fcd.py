"""SUMO's floating-car data (FCD) read back as the space-time grid of ``spacetime.npz``.

SUMO writes one snapshot of every vehicle (lane, position, speed) in the middle of each
:data:`SPACETIME_STEP_S` bin of the schedule; :func:`spacetime` bins them by
:data:`SPACETIME_BIN_M` along the road.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from mchca import SPACETIME_BIN_M, SPACETIME_INTERVAL_S, SpaceTime, units

if TYPE_CHECKING:
    from pathlib import Path

    from sumo_net.net.network import Layout

SPACETIME_STEP_S = round(SPACETIME_INTERVAL_S)
"""Time bin of ``spacetime.npz`` in whole seconds (SUMO's FCD period); one snapshot in the
middle of each."""


def fcd_options(fcd: Path, schedule_start_s: int) -> list[str]:
    """SUMO command-line options that write the snapshots into the CSV file ``fcd``."""
    return [
        "--fcd-output",
        str(fcd),
        "--fcd-output.attributes",
        "lane,pos,speed",
        "--device.fcd.begin",
        str(schedule_start_s + SPACETIME_STEP_S // 2),
        "--device.fcd.period",
        str(SPACETIME_STEP_S),
    ]


def spacetime(fcd: Path, layout: Layout, *, schedule_start_s: int, duration_s: int) -> SpaceTime:
    """Space-time density and speed, all lanes, from the FCD snapshots (one per minute).

    Density: vehicles in the 100 m bin per km per main lane (vehicles on acceleration and
    deceleration lanes included); speed: their mean, km/h, NaN in an empty bin.
    """
    bins = math.ceil(layout.road_length_m / SPACETIME_BIN_M - 1e-9)
    steps = math.ceil(duration_s / SPACETIME_STEP_S)
    counts = np.zeros((steps, bins))
    speed_sum = np.zeros((steps, bins))
    if fcd.exists() and fcd.stat().st_size > 0:
        table = pd.read_csv(fcd, sep=";").dropna(subset=["vehicle_id"])
        edge = table["vehicle_lane"].astype(str).str.rsplit("_", n=1).str[0]
        start = edge.map(layout.edge_start_m())
        keep = start.notna()
        x = (start[keep] + table.loc[keep, "vehicle_pos"]).to_numpy()
        t = table.loc[keep, "timestep_time"].to_numpy()
        v = table.loc[keep, "vehicle_speed"].to_numpy()
        ti = np.floor((t - schedule_start_s) / SPACETIME_STEP_S).astype(int)
        bi = np.clip(np.floor(x / SPACETIME_BIN_M).astype(int), 0, bins - 1)
        ok = (ti >= 0) & (ti < steps)
        np.add.at(counts, (ti[ok], bi[ok]), 1.0)
        np.add.at(speed_sum, (ti[ok], bi[ok]), v[ok])
    lanes = lane_count_per_bin(layout, SPACETIME_BIN_M)
    widths_km = (
        np.minimum(SPACETIME_BIN_M, layout.road_length_m - np.arange(bins) * SPACETIME_BIN_M)
        / 1000.0
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        density = counts / (widths_km * lanes)[None, :]
        speed = np.where(counts > 0, speed_sum / counts / units.km_h_to_m_s(1.0), np.nan)
    return SpaceTime(
        position_m=np.arange(bins) * SPACETIME_BIN_M,
        t_start_min=np.arange(steps) * units.steps_to_min(SPACETIME_STEP_S),
        density_veh_km_lane=density,
        speed_km_h=speed,
    )


def lane_count_per_bin(layout: Layout, bin_m: float) -> np.ndarray:
    """Mean topology (main) lanes over each ``bin_m`` bin of the road."""
    bins = math.ceil(layout.road_length_m / bin_m - 1e-9)
    lanes = np.zeros(bins)
    for edge in layout.edges:
        first = int(edge.start_m // bin_m)
        last = min(bins - 1, int((edge.end_m - 1e-9) // bin_m))
        for b in range(first, last + 1):
            lo = max(edge.start_m, b * bin_m)
            hi = min(edge.end_m, (b + 1) * bin_m, layout.road_length_m)
            lanes[b] += edge.main_lanes * max(0.0, hi - lo)
    widths = np.minimum(bin_m, layout.road_length_m - np.arange(bins) * bin_m)
    return np.asarray(lanes / widths)
