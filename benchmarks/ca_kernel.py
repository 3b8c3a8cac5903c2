"""The compiled kernel alone on the default road, repeated from one saved state: CPU ns per
vehicle-update, minimum and median of N repeats, and the split by phase. Prints figures.

For A/B comparisons of kernel changes on a shared machine: each repeat starts from the
same state (the default road after WARMUP_STEPS at the first period's inflow) and runs
STEPS_PER_PERIOD steps at each demand period's inflow in turn, with the detectors and the
space-time grid on; the minimum over repeats filters out the time another process took
from the core or its caches. The seed, the state and so the moves are the same in every
repeat (the script checks that the vehicle-updates agree). Run the same script on two
checkouts one after another (``PYTHONPATH=...``) and compare the minima.
"""

from __future__ import annotations

import argparse
import copy
import os
import time

import numpy as np

from mchca import load_topology, units
from mchca.ca import kernel as _kernel
from mchca.ca import model as _model
from mchca.ca import study as _study
from mchca.ca.model import ModelParams, RoadLayout, Simulation

WARMUP_STEPS = 60_000
STEPS_PER_PERIOD = 1_500


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=7, help="timed repeats (default 7)")
    args = parser.parse_args()
    topology = load_topology()
    layout = RoadLayout.from_topology(topology)
    params = ModelParams.from_topology(topology)
    sim = Simulation(layout, params, 1, q_out=_study.toll_q_out(topology, params, layout))

    def inflows(inflow_veh_h: float) -> dict[str, object]:
        q_on, q_off = _study._ramp_probabilities(topology, inflow_veh_h)  # noqa: SLF001 - the study's own ramp split
        q_in = units.veh_h_to_veh_per_step(inflow_veh_h) / topology.entry_lanes
        return {"q_in": q_in, "q_on": q_on, "q_off": q_off}

    sim.advance(WARMUP_STEPS, **inflows(topology.demand.periods[0].inflow_veh_h), detectors=False)  # type: ignore[arg-type]
    per_update: list[float] = []
    phases: list[np.ndarray] = []
    updates: set[int] = set()
    for _ in range(args.repeat):
        run = copy.deepcopy(sim)
        start_updates = run.counter("VEHICLE_UPDATES")
        _model.PHASE_CYCLES = np.zeros(len(_kernel.PHASES), np.int64)
        cpu = time.process_time()
        for period in topology.demand.periods:
            run.advance(STEPS_PER_PERIOD, **inflows(period.inflow_veh_h), record=True)  # type: ignore[arg-type]
        cpu = time.process_time() - cpu
        done = run.counter("VEHICLE_UPDATES") - start_updates
        updates.add(done)
        per_update.append(cpu / done * 1e9)
        phases.append(_model.PHASE_CYCLES / _model.PHASE_CYCLES.sum() * per_update[-1])
    _model.PHASE_CYCLES = np.zeros(0, np.int64)
    best = int(np.argmin(per_update))
    print(
        f"kernel: {min(per_update):.2f} ns per vehicle-update (CPU, minimum of {args.repeat}; "
        f"median {float(np.median(per_update)):.2f}), {updates.pop():.3e} updates a repeat "
        f"(the same in every repeat: {not updates})"
    )
    split = ", ".join(f"{p} {x:.2f}" for p, x in zip(_kernel.PHASES, phases[best], strict=True))
    print(f"by phase (ns per update, fastest repeat): {split}")
    print(f"machine load (1-min average): {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
