"""The whole default study (Mexico City-Cuernavaca, warm-up 10 L then 6 h): wall seconds and
vehicle-updates per second of ``mchca run``. Prints figures only.

The toll calibration's result is kept on disk (mchca/ca/toll.py). ``--toll cold`` (the
default) times the study with the calibration run, from an empty cache; ``--toll warm``
as a second run on the same machine finds it. ``--repeat N`` repeats the timed run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from typing import TYPE_CHECKING

from mchca import load_topology, run_study
from mchca.ca.toll import calibrate_q_out

if TYPE_CHECKING:
    from mchca import Topology


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--toll", choices=("cold", "warm"), default="cold")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    topology = load_topology()
    run_study(
        topology.model_copy(update={"demand": topology.demand.model_copy(update={"warmup": 10})}),
        seed=1,
    )  # compile outside the timing; it also stores the toll calibration
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as empty:
            if args.toll == "cold":
                os.environ["XDG_CACHE_HOME"] = empty  # the calibration's disk cache, empty
            calibrate_q_out.cache_clear()
            timed_run(topology, args.toll)


def timed_run(topology: Topology, toll: str) -> None:
    """One default study, timed; prints its figures."""
    start = time.perf_counter()
    cpu_start = time.process_time()
    result = run_study(topology, seed=1)
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    meta = result.metadata
    load = os.getloadavg()[0]
    print(f"default study: {meta['sim_seconds']:.0f} simulated s ({meta['warmup_steps']} warm-up)")
    print(f"machine load (1-min average) at the end: {load:.2f}")
    calibration = "run (cold cache)" if toll == "cold" else "read from the disk cache (warm)"
    print(
        f"wall: {wall:.2f} s, CPU: {cpu:.2f} s (toll calibration {calibration}; compilation cached)"
    )
    print(f"vehicle-updates: {meta['vehicle_updates']:.3e}")
    print(
        f"vehicle-updates/s: {meta['vehicle_updates'] / wall:.3e} (wall), "
        f"{meta['vehicle_updates'] / cpu:.3e} (CPU)"
    )
    print(
        f"toll: capacity {meta['toll_capacity_veh_h']:.0f} veh/h, "
        f"measured saturated outflow {meta['toll_outflow_veh_h']:.0f} veh/h"
    )


if __name__ == "__main__":
    main()
