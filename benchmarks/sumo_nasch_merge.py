"""NaSch, Krauss and IDM at an on-ramp merge and a lane drop (the figures in docs/sumo.md).

    .venv/bin/python benchmarks/sumo_nasch_merge.py            # inflows 2500 and 3300 veh/h

A 6 km road: 3 lanes with an on-ramp (share 0.2, 150 m acceleration lane) at 1.5 km, then
2 lanes from 3 km; 10 min warm-up and 20 min at the inflow, seed 1.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

from mchca import topology_from_dict
from sumo_net import run_sumo_study


def merge_road(inflow_veh_h: float) -> dict[str, Any]:
    return {
        "road": {"name": "merge and lane drop", "length_m": 6000.0},
        "sections": [
            {"start_m": 0.0, "end_m": 3000.0, "lanes": 3},
            {"start_m": 3000.0, "end_m": 6000.0, "lanes": 2},
        ],
        "on_ramps": [{"id": "in", "position_m": 1500.0, "length_m": 150.0, "share": 0.2}],
        "detectors": [
            {"id": "before_ramp", "position_m": 1000.0},
            {"id": "after_ramp", "position_m": 2000.0},
            {"id": "before_drop", "position_m": 2800.0},
            {"id": "after_drop", "position_m": 3500.0},
        ],
        "demand": {
            "warmup": 600,
            "periods": [{"duration_min": 20.0, "inflow_veh_h": inflow_veh_h}],
        },
    }


def main() -> None:
    print("inflow  model   collisions  emergency_braking  flow_after_drop  speed_before_drop")
    with tempfile.TemporaryDirectory() as scratch:
        for inflow in (2500.0, 3300.0):
            for model in ("krauss", "nasch", "idm"):
                out = run_sumo_study(
                    topology_from_dict(merge_road(inflow)),
                    Path(scratch) / f"{model}{inflow:g}",
                    car_following=model,
                    seed=1,
                )
                info = json.loads((out / "run.json").read_text())
                means = (
                    pd.read_csv(out / "detectors.csv").groupby("detector").mean(numeric_only=True)
                )
                print(
                    f"{inflow:6g}  {model:6}  {info['collisions']:10d}  "
                    f"{info['emergency_braking']:17d}  "
                    f"{means.loc['after_drop', 'flow_veh_h']:15.0f}  "
                    f"{means.loc['before_drop', 'speed_km_h']:17.1f}"
                )


if __name__ == "__main__":
    main()
