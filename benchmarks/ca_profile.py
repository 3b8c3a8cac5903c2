"""Where the default study's time goes, by kernel phase, in ns per vehicle-update.

How it is measured (one core, compilation cached outside the timing):

* The kernel's ``advance_road`` reads the CPU's cycle counter around each phase of every
  step when ``_model.PHASE_CYCLES`` holds one slot per ``_kernel.PHASES`` entry
  (two reads per phase and step, about 25 cycles each: far below 1 % of a step's work).
  The cycle counter's rate is measured against ``time.perf_counter``.
* Detector and space-time accumulation happens inside the movement pass, per vehicle, so
  it is not timed by counter reads (they would cost more than the work). It is the
  difference between the movement phase of the study as run and of a second, identical
  run with accumulation switched off (no detectors, no space-time grid). Accumulation only
  observes, so both runs make the same moves: the script checks that their counters agree.
* The toll calibration (runs of one booth lane, cached per capacity in memory and on disk)
  is timed as a whole, from empty caches, with its own vehicle-updates; it is also shown
  spread over the study's updates.
* "driver" is the study's wall time outside the kernel (Python loop, detector rows,
  output building).

All figures are wall time: on a loaded machine they include time the process waited for
a core, and the accumulation difference of two runs carries their run-to-run noise
(several ns per update at a 1-min load of 6-7 on two cores). The warm-up fills no
accumulator (its sums are discarded), so accumulation is paid in the schedule only.
Prints figures only; ``--repeat N`` repeats the whole measurement (default 1).
"""

from __future__ import annotations

import argparse
import inspect
import os
import tempfile
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from mchca import load_topology, run_study
from mchca.ca import kernel as _kernel
from mchca.ca import model as _model
from mchca.ca import study as _study
from mchca.ca.toll import calibrate_q_out

if TYPE_CHECKING:
    from collections.abc import Callable

_RECORD = list(inspect.signature(_kernel.advance_road.py_func).parameters).index("record")


def _tiny_sim() -> _model.Simulation:
    layout = _model.RoadLayout.uniform(2000, 3)
    params = _model.ModelParams(vmax=(5, 3), alpha=(0.75, 0.75), R=0.2, slow_share=0.2)
    return _model.Simulation(layout, params, 1)


def cycles_per_ns() -> float:
    """Cycle-counter ticks per ns: one long kernel call timed by both clocks."""
    sim = _tiny_sim()
    sim.advance(500, q_in=0.2)  # compile and fill the road
    probe = np.zeros(len(_kernel.PHASES), np.int64)
    _model.PHASE_CYCLES = probe
    start = time.perf_counter()
    sim.advance(20_000, q_in=0.2)
    wall = time.perf_counter() - start
    _model.PHASE_CYCLES = np.zeros(0, np.int64)
    return float(probe.sum()) / (wall * 1e9)


class _Probe:
    """Wraps the model's kernel entry: per-phase cycles and vehicle-updates, by bucket."""

    def __init__(self, kernel: Callable[..., None], *, accumulate: bool) -> None:
        self.kernel = kernel
        self.accumulate = accumulate
        self.bucket = "study"
        self.cycles = {b: np.zeros(len(_kernel.PHASES), np.int64) for b in ("study", "toll")}
        self.updates = {"study": 0, "toll": 0}
        self.kernel_wall = {"study": 0.0, "toll": 0.0}

    def __call__(self, *args: Any) -> None:  # noqa: ANN401 - the kernel's own arguments
        counters = args[-2]
        before = int(counters[_kernel.VEHICLE_UPDATES])
        if not self.accumulate:
            args = self._without_accumulation(args)
        _model.PHASE_CYCLES = self.cycles[self.bucket]
        start = time.perf_counter()
        self.kernel(*args)
        self.kernel_wall[self.bucket] += time.perf_counter() - start
        self.updates[self.bucket] += int(counters[_kernel.VEHICLE_UPDATES]) - before

    @staticmethod
    def _without_accumulation(args: tuple[Any, ...]) -> tuple[Any, ...]:
        recorders = dict(zip(_kernel.RECORDERS, args[_RECORD + 1], strict=True))
        cells = recorders["det_of_cell"].shape[0]
        empty = np.zeros(0, np.int64)
        recorders.update(
            det_of_cell=np.full(cells, -1, np.int64),
            det_start=empty,
            next_det=np.zeros_like(recorders["next_det"]),
            det_occupancy=empty,
            det_speed_sum=empty,
            det_crossings=empty,
        )
        out = list(args)
        out[_RECORD] = 0
        out[_RECORD + 1] = tuple(recorders[name] for name in _kernel.RECORDERS)
        return tuple(out)


def profile_once(*, accumulate: bool) -> tuple[_Probe, float, dict[str, Any]]:
    """One default study (toll calibration included) through a probe; its wall seconds."""
    topology = load_topology()
    probe = _Probe(_kernel.advance_road, accumulate=accumulate)
    original_kernel = _model._advance_road  # noqa: SLF001 - the profiler wraps the entry
    original_calibrate = _study.calibrate_q_out

    def calibrate(*args: Any) -> float:  # noqa: ANN401 - calibrate_q_out's arguments
        probe.bucket = "toll"
        try:
            return original_calibrate(*args)
        finally:
            probe.bucket = "study"

    calibrate_q_out.cache_clear()
    os.environ["XDG_CACHE_HOME"] = tempfile.mkdtemp()  # the calibration's disk cache, empty
    _model._advance_road = probe  # noqa: SLF001
    _study.calibrate_q_out = calibrate  # type: ignore[assignment]
    try:
        start = time.perf_counter()
        result = run_study(topology, seed=1)
        wall = time.perf_counter() - start
    finally:
        _model._advance_road = original_kernel  # noqa: SLF001
        _study.calibrate_q_out = original_calibrate
        _model.PHASE_CYCLES = np.zeros(0, np.int64)
    return probe, wall, result.metadata


def report(per_ns: float) -> None:
    full, wall, meta = profile_once(accumulate=True)
    bare, _, meta_bare = profile_once(accumulate=False)
    same = all(
        meta[k] == meta_bare[k]
        for k in ("vehicle_updates", "exited", "lane_changes_left", "overtaking_ban_interventions")
    )
    updates = full.updates["study"]
    ns = {
        phase: full.cycles["study"][i] / per_ns / updates for i, phase in enumerate(_kernel.PHASES)
    }
    movement_bare = bare.cycles["study"][_kernel.PHASES.index("movement")] / per_ns / updates
    toll_ns = full.kernel_wall["toll"] * 1e9
    driver_s = wall - full.kernel_wall["study"] - full.kernel_wall["toll"]
    print(
        f"default study, seed 1: {updates:.3e} vehicle-updates in {wall:.2f} s wall "
        f"= {updates / wall:.3e} vehicle-updates/s (toll calibration included)"
    )
    print("ns per vehicle-update (study's updates):")
    for phase in _kernel.PHASES:
        print(f"  {phase:<28s} {ns[phase]:6.2f}")
    print(f"    of which movement proper   {movement_bare:6.2f}")
    print(
        f"    of which accumulation      {ns['movement'] - movement_bare:6.2f}"
        f"  (runs agree: {same})"
    )
    print(f"  toll calibration             {toll_ns / updates:6.2f}", end="")
    print(
        f"  ({full.kernel_wall['toll']:.2f} s, {full.updates['toll']:.2e} updates, "
        f"{toll_ns / max(full.updates['toll'], 1):.1f} ns each)"
    )
    print(f"  driver (Python, outputs)     {driver_s * 1e9 / updates:6.2f}")
    print(f"  total                        {wall * 1e9 / updates:6.2f}")
    print(f"machine load (1-min average): {os.getloadavg()[0]:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    topology = load_topology()
    short = topology.demand.model_copy(update={"warmup": 10})
    run_study(topology.model_copy(update={"demand": short}), seed=1)  # compile
    per_ns = cycles_per_ns()
    print(f"cycle counter: {per_ns:.3f} ticks/ns")
    for _ in range(args.repeat):
        report(per_ns)


if __name__ == "__main__":
    main()
