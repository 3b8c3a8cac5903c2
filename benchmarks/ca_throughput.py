"""CA kernel throughput: vehicle-updates per second on one core.

A 100,000-cell ring at densities 0.1 and 0.2 (the paper's vmax 5, R 0.2, alpha 0.75),
and the packaged open-road example (5 km, one lane, toll booth). Prints figures only.
"""

from __future__ import annotations

import time

import numpy as np

from mchca import load_topology, run_study
from mchca.ca import kernel as _kernel
from mchca.ca.model import ModelParams
from mchca.ca.ring import ring_state
from mchca.ca.toll import calibrate_q_out
from mchca.topology.load import EXAMPLE_TOPOLOGY, packaged_topology_path

RING_CELLS = 100_000
RING_STEPS = 2_000


def ring(rho: float, update: str = "ordered") -> float:
    params = ModelParams(vmax=(5, 5), alpha=(0.75, 0.75), R=0.2, slow_share=0.0)
    rng = np.random.default_rng(1)
    pos, vel, typ = ring_state(RING_CELLS, int(rho * RING_CELLS), rng)
    counters = np.zeros(_kernel.N_COUNTERS, np.int64)
    mode = _kernel.UPDATE_ORDERED if update == "ordered" else _kernel.UPDATE_PARALLEL
    args = (np.array(params.vmax), params.anticipation_table(), typ, RING_CELLS, 0.2, mode)
    settle = _kernel.seed_stream(rng)
    _kernel.ring_advance(pos, vel, *args, 200, settle, counters)  # compile and settle
    stream = _kernel.seed_stream(rng)
    start = time.perf_counter()
    _, updates = _kernel.ring_advance(pos, vel, *args, RING_STEPS, stream, counters)
    return updates / (time.perf_counter() - start)


def main() -> None:
    for rho in (0.1, 0.2):
        for update in ("ordered", "parallel"):
            rate = ring(rho, update)
            print(f"ring {RING_CELLS} cells, rho {rho}, {update}: {rate:.3e} vehicle-updates/s")
    topology = load_topology(packaged_topology_path(EXAMPLE_TOPOLOGY))
    run_study(topology, seed=1)  # compile; its toll calibration is now cached
    kernel = run_study(topology, seed=2).metadata
    calibrate_q_out.cache_clear()
    whole = run_study(topology, seed=2).metadata
    print(
        f"open road example ({topology.road.length_m / 1000:g} km, "
        f"{kernel['sim_seconds']:.0f} s simulated): "
        f"{kernel['vehicle_updates_per_s']:.3e} vehicle-updates/s "
        f"({kernel['vehicle_updates']} updates in {kernel['wall_seconds']:.3f} s wall); "
        f"with the toll calibration {whole['wall_seconds']:.3f} s wall"
    )


if __name__ == "__main__":
    main()
