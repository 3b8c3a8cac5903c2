"""Cost of the capacity match, and what it changes, on a lane-drop road.

    .venv/bin/python benchmarks/capacity_match.py                       # tests' 6 km road
    .venv/bin/python benchmarks/capacity_match.py --topology road.toml --out results/b

With an empty cache directory of its own (so the first calibration is really the first),
it prints: the first calibration's wall time and SUMO runs (and the fundamental diagrams'
extra time), the cached one's, the wall time of ``mchca pair --match none`` and of the
cached ``--match capacity`` pair, the discharge of both models at each matched bottleneck
before and after matching, and the jam onsets (min) at every detector in both pairs.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import pandas as pd

from comparison import run_pair
from mchca import load_topology
from sumo_net import capacity_match

DEFAULT_TOPOLOGY = Path(__file__).parent.parent / "tests" / "data" / "lane_drop.toml"


def _pair(topology: Path, out: Path, match: str) -> float:
    started = time.perf_counter()
    run_pair(
        topology_path=topology,
        overrides={},
        out_dir=out,
        seed=1,
        car_following="krauss",
        variant=None,
        progress=False,
        match=match,
    )
    return time.perf_counter() - started


def _bottlenecks(record: dict[str, object], label: str) -> None:
    entries = record.get("bottlenecks") or []
    assert isinstance(entries, list)
    for b in entries:
        lanes = b["lanes_after"]
        print(
            f"  {label:8s} {b['bottleneck']} @ {b['position_m']:.0f} m: "
            f"CA {b['target_veh_h']:.0f} +- {b['target_stderr_veh_h']:.0f} veh/h "
            f"({b['target_veh_h'] / lanes:.0f}/lane), SUMO {b['achieved_veh_h']:.0f} +- "
            f"{b['achieved_stderr_veh_h']:.0f} ({b['achieved_veh_h'] / lanes:.0f}/lane), "
            f"gap {100 * b['gap']:+.1f} %, collisions {b['collisions']}, "
            f"teleports {b['teleports']}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--topology", type=Path, default=DEFAULT_TOPOLOGY)
    parser.add_argument("--out", type=Path, default=None, help="keep the pairs here")
    args = parser.parse_args()
    topology = load_topology(args.topology)
    with tempfile.TemporaryDirectory() as scratch:
        os.environ["XDG_CACHE_HOME"] = str(Path(scratch) / "cache")
        out = args.out or Path(scratch) / "pairs"
        started = time.perf_counter()
        first = capacity_match(topology, "capacity")
        first_wall = time.perf_counter() - started
        record = first.record
        print(f"topology: {topology.road.name}")
        print(
            f"first calibration: {first_wall:.1f} s wall ({record['wall_s']:.1f} s matching, "
            f"{record['sumo_runs']} SUMO cut-out runs; fundamental diagrams "
            f"{record.get('fd_wall_s', 0.0):.1f} s); tuning {record['tuning']}"
        )
        for t in record.get("search", []):
            print(
                f"  tried tau {t['tau_s']:.3f} s: {t['discharge_veh_h']:.0f} veh/h, "
                f"collisions {t['collisions']}, teleports {t['teleports']}, {t['wall_s']:.1f} s"
            )
        started = time.perf_counter()
        again = capacity_match(topology, "capacity")
        cached_wall = time.perf_counter() - started
        print(f"cached calibration: {cached_wall:.2f} s ({again.record['cache']})")
        none_wall = _pair(args.topology, out / "none", "none")
        none_again = _pair(args.topology, out / "none-again", "none")
        cap_wall = _pair(args.topology, out / "capacity", "capacity")
        print(
            f"pair --match none: {none_wall:.1f} s (first, measuring the gap), "
            f"{none_again:.1f} s (cached); pair --match capacity (cached): {cap_wall:.1f} s"
        )
        for name in ("none", "capacity"):
            run = json.loads((out / name / "sumo" / "run.json").read_text("utf-8"))
            print(
                f"--match {name}: SUMO step {run['step_length_s']} s, "
                f"{run['sumo_wall_seconds']:.1f} s stepping, collisions {run['collisions']}, "
                f"teleports {run['teleports']}"
            )
            _bottlenecks(run["calibration"], name)
            table = pd.read_csv(out / name / "comparison.csv")
            cols = ["detector", "position_m", "onset_ca_min", "onset_sumo_min"]
            print(table[cols].to_string(index=False))


if __name__ == "__main__":
    main()
