"""CA ensemble of the default study (Mexico City-Cuernavaca, 10 L warm-up, 6 h) on a local
Dask cluster: wall time of N seeds and the 100-seed figure extrapolated from it.

Usage: python benchmarks/ensemble_ca.py [SEEDS] [WORKERS] [OUT]
(defaults: 20 seeds, 2 workers, a temporary directory). Prints figures only; give OUT to
keep the ensemble's outputs (a rerun there skips finished seeds, so time a fresh OUT).
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from comparison import run_ensemble

TARGET_SEEDS = 100


def main() -> None:
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    workers = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(sys.argv[3]) if len(sys.argv) > 3 else Path(scratch) / "ens"
        started = time.perf_counter()
        result = run_ensemble(model="ca", seeds=range(1, seeds + 1), out_dir=out, workers=workers)
        wall = time.perf_counter() - started
        runs = [json.loads((d / "run.json").read_text()) for d in result.run_dirs]
    run_wall = sum(r["wall_seconds"] for r in runs)
    overhead = wall - result.summary["wall_seconds"]
    per_seed = result.summary["wall_seconds"] / seeds
    print(f"{seeds} CA seeds of the default study, {workers} worker processes")
    print(f"wall: {wall:.1f} s (runs and their summary {result.summary['wall_seconds']:.1f} s)")
    print(f"one run alone: {run_wall / len(runs):.1f} s wall on average (sum {run_wall:.1f} s)")
    print(f"failed: {len(result.failed)}")
    print(
        f"extrapolated to {TARGET_SEEDS} seeds (linear in seeds, measured per-seed wall "
        f"{per_seed:.2f} s): {overhead + per_seed * TARGET_SEEDS:.0f} s "
        f"= {(overhead + per_seed * TARGET_SEEDS) / 60:.1f} min (target <= 6 min)"
    )


if __name__ == "__main__":
    main()
