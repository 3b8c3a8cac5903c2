"""SUMO ensemble on a local Dask cluster against the same runs one after another.

Usage: python benchmarks/ensemble_sumo.py [SEEDS] [WORKERS] [KEY=VALUE ...]
(defaults: 4 seeds, 2 workers, the default study with the pair's warm-up). ``KEY=VALUE``
are topology overrides, e.g. to shorten the schedule for a quick figure. The serial time
is measured: the same seeds run one after another in this process (the first one also
before the clock, to load SUMO). Prints figures only.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from comparison import run_ensemble
from comparison.batch.ensemble import ensemble_topology
from sumo_net import run_sumo_study

TARGET_RATIO = 0.6


def main() -> None:
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 4
    workers = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    overrides = dict(arg.split("=", 1) for arg in sys.argv[3:])
    topology, _ = ensemble_topology("sumo", None, overrides, None)
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch)
        started = time.perf_counter()
        result = run_ensemble(
            model="sumo",
            seeds=range(1, seeds + 1),
            out_dir=out / "ens",
            overrides=overrides,
            workers=workers,
        )
        parallel = time.perf_counter() - started
        started = time.perf_counter()
        for seed in range(1, seeds + 1):
            run_sumo_study(topology, out / f"serial{seed}", seed=seed)
        serial = time.perf_counter() - started
    print(f"{seeds} SUMO seeds, {workers} worker processes, overrides {overrides or 'none'}")
    print(f"ensemble wall: {parallel:.1f} s (failed: {len(result.failed)})")
    print(f"one after another: {serial:.1f} s")
    print(f"ratio: {parallel / serial:.2f} (target <= {TARGET_RATIO})")


if __name__ == "__main__":
    main()
