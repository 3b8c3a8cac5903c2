"""How long loading a topology takes with many events: 100, 200, 400 and 800 lane closures.

Each closure is lane 1 of 100 m on a two-lane 100 km road, 200 m apart and each 0.1 min
later than the one before, so every pair may overlap in time and the checks must sweep.
Prints the best of ``--repeat`` (default 3) loads per count, in seconds.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from mchca import topology_from_dict

COUNTS = (100, 200, 400, 800)
LENGTH_M = 100_000.0


def many_closures(n: int) -> dict[str, Any]:
    """A raw topology with ``n`` valid lane closures."""
    events = [
        {
            "kind": "lane_closure",
            "lanes": [1],
            "from_m": 100.0 + 200.0 * (k % 400),
            "to_m": 200.0 + 200.0 * (k % 400),
            "start_min": 1.0 + 0.1 * k,
            "end_min": 6.0 + 0.1 * k,
        }
        for k in range(n)
    ]
    return {
        "road": {"length_m": LENGTH_M},
        "sections": [{"start_m": 0.0, "end_m": LENGTH_M, "lanes": 2}],
        "demand": {"warmup": 0, "periods": [{"duration_min": 200.0, "inflow_veh_h": 1000.0}]},
        "events": events,
    }


def main() -> None:
    """Print the load time per number of events."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    topology_from_dict(many_closures(1))  # imports and first-call costs out of the timings
    for n in COUNTS:
        data = many_closures(n)
        best = float("inf")
        for _ in range(args.repeat):
            start = time.perf_counter()
            topology_from_dict(data)
            best = min(best, time.perf_counter() - start)
        print(f"{n:4d} events: {best:.3f} s")


if __name__ == "__main__":
    main()
