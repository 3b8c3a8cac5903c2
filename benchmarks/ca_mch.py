"""The whole default study (Mexico City-Cuernavaca, warm-up 10 L then 6 h): wall seconds and
vehicle-updates per second of ``mchca run``. Prints figures only."""

from __future__ import annotations

import os
import time

from mchca import load_topology, run_study
from mchca._toll import calibrate_q_out


def main() -> None:
    topology = load_topology()
    run_study(
        topology.model_copy(update={"demand": topology.demand.model_copy(update={"warmup": 10})}),
        seed=1,
    )  # compile outside the timing
    calibrate_q_out.cache_clear()  # time the toll calibration too
    start = time.perf_counter()
    cpu_start = time.process_time()
    result = run_study(topology, seed=1)
    wall = time.perf_counter() - start
    cpu = time.process_time() - cpu_start
    meta = result.metadata
    load = os.getloadavg()[0]
    print(f"default study: {meta['sim_seconds']:.0f} simulated s ({meta['warmup_steps']} warm-up)")
    print(f"machine load (1-min average) at the end: {load:.2f}")
    print(f"wall: {wall:.1f} s, CPU: {cpu:.1f} s (toll calibration included, compilation not)")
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
