"""Wall time and vehicle-updates/s of the SUMO twin on the default (Mexico-Cuernavaca) study.

    .venv/bin/python benchmarks/sumo_default.py                 # the paper's 10 L warm-up
    .venv/bin/python benchmarks/sumo_default.py --warmup 3600   # a shorter warm-up
    .venv/bin/python benchmarks/sumo_default.py --car-following nasch --out results/b

Prints the figures and where and when the road jams (detectors whose 5-minute speed fell
below 40 km/h), read from the run's own outputs.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import pandas as pd

from mchca import load_topology
from sumo_net import run_sumo_study

JAM_SPEED_KM_H = 40.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--warmup", type=int, default=None, help="warm-up steps (default 10 L)")
    parser.add_argument("--car-following", default="krauss", choices=("krauss", "nasch", "idm"))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None, help="keep the run here")
    parser.add_argument("--progress", action="store_true")
    args = parser.parse_args()
    overrides = {} if args.warmup is None else {"demand.warmup": str(args.warmup)}
    topology = load_topology(None, overrides)
    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or Path(scratch) / "sumo"
        started = time.perf_counter()
        run_sumo_study(
            topology,
            out,
            seed=args.seed,
            car_following=args.car_following,
            progress=args.progress,
            options={"benchmark": "sumo_default", **overrides},
        )
        wall = time.perf_counter() - started
        info = json.loads((out / "run.json").read_text())
        table = pd.read_csv(out / "detectors.csv")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"default study, {args.car_following}, warm-up {topology.warmup_steps} steps")
    print(f"  simulated          {info['sim_seconds']} s")
    print(f"  wall (all)         {wall:.1f} s   (SUMO stepping {info['sumo_wall_seconds']:.1f} s)")
    print(f"  vehicle updates    {info['vehicle_updates']:,}")
    print(f"  vehicle-updates/s  {info['vehicle_updates_per_s']:,.0f}")
    print(f"  load average (1 min) at the end: {load:.2f} on {os.cpu_count()} CPUs")
    print(f"  inserted {info['inserted']:,}, exited {info['exited']:,}, ", end="")
    print(f"backlog at end {info['backlog_at_end']}, teleports {info['teleports']}, ", end="")
    print(f"collisions {info['collisions']}")
    print(f"  toll saturated outflow {info['toll_outflow_veh_h']} veh/h ", end="")
    print(f"(capacity {topology.toll.capacity_veh_h if topology.toll else None} veh/h)")
    jammed = table[table["speed_km_h"] < JAM_SPEED_KM_H]
    if jammed.empty:
        print(f"  no detector below {JAM_SPEED_KM_H:g} km/h")
        return
    print(f"  jammed (5-min speed < {JAM_SPEED_KM_H:g} km/h), from upstream:")
    spans = (
        jammed.groupby(["detector", "position_m"])
        .agg(first=("t_start_min", "min"), last=("t_end_min", "max"), count=("t_end_min", "size"))
        .reset_index()
        .sort_values("position_m")
    )
    for row in spans.itertuples():
        print(
            f"    {row.detector:>4} at {row.position_m / 1000:5.1f} km: first jammed interval "
            f"min {row.first:g}, last ends min {row.last:g} ({row.count} intervals)"
        )


if __name__ == "__main__":
    main()
