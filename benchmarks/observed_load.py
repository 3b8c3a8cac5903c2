"""Wall time of reading the A5 day (31 loop files, 24 h at 1 min) as a source, and of
``mchca observed reconstruct`` on it.

Run from the repository root: ``python benchmarks/observed_load.py [OBSERVED_ROOT]``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from comparison import load_source

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """Print both wall times (s)."""
    observed = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared" / "observed"
    table = observed / "A5S_2001_06_11" / "stations.csv"
    start = time.perf_counter()
    source = load_source(table)
    loaded = time.perf_counter() - start
    assert source.spacetime is not None
    rows = len(source.fine) if source.fine is not None else 0
    shape = source.spacetime.speed_km_h.shape
    print(f"load_source(A5): {loaded:.2f} s ({rows} 1-min rows, grid [t, x] {shape})")
    with tempfile.TemporaryDirectory() as scratch:
        command = [sys.executable, "-m", "mchca", "observed", "reconstruct", str(table)]
        start = time.perf_counter()
        out = str(Path(scratch) / "a5")
        subprocess.run([*command, "--out", out], check=True, cwd=ROOT)  # noqa: S603 - our own argv
        print(f"mchca observed reconstruct (A5): {time.perf_counter() - start:.2f} s")


if __name__ == "__main__":
    main()
