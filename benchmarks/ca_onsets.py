"""Jam onsets of the default study at D17 and D15 over seeds 1-20: the model-behaviour check
of kernel speed work (issue 12). Prints each seed's onsets and the medians (min from the
start of the first demand period).

Onset: the start of the first run of at least 2 consecutive 5-min detector intervals with
mean speed below 40 km/h or density above 40 veh/km/lane (the defaults of the comparison's
jam detection, written out here so this check does not move when that package does).
``--seeds N`` runs seeds 1..N (default 20); each run takes about 5-10 s on one core.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from mchca import load_topology, run_study

SPEED_BELOW_KM_H = 40.0
DENSITY_ABOVE_VEH_KM_LANE = 40.0
MIN_INTERVALS = 2
DETECTORS = ("D17", "D15")


def onset_min(t_start: np.ndarray, density: np.ndarray, speed: np.ndarray) -> float:
    """Start (min) of the first run of MIN_INTERVALS jammed intervals; NaN if none."""
    jammed = (np.nan_to_num(speed, nan=np.inf) < SPEED_BELOW_KM_H) | (
        density > DENSITY_ABOVE_VEH_KM_LANE
    )
    run = 0
    for i, flag in enumerate(jammed):
        run = run + 1 if flag else 0
        if run == MIN_INTERVALS:
            return float(t_start[i - MIN_INTERVALS + 1])
    return math.nan


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    topology = load_topology()
    onsets: dict[str, list[float]] = {d: [] for d in DETECTORS}
    start = time.perf_counter()
    for seed in range(1, args.seeds + 1):
        table = run_study(topology, seed=seed).detectors
        row = []
        for det in DETECTORS:
            rows = table[table["detector"] == det].sort_values("t_start_min")
            value = onset_min(
                rows["t_start_min"].to_numpy(),
                rows["density_veh_km_lane"].to_numpy(),
                rows["speed_km_h"].to_numpy(),
            )
            onsets[det].append(value)
            row.append(f"{det} {value:6.1f}")
        print(f"seed {seed:2d}: " + ", ".join(row), flush=True)
    for det in DETECTORS:
        values = np.array(onsets[det])
        print(
            f"{det}: median onset {np.nanmedian(values):.1f} min "
            f"({np.isnan(values).sum()} of {values.size} seeds without a jam)"
        )
    print(f"wall: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
