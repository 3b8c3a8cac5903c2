"""The whole report of the A5 (Frankfurt, 11 June 2001) from its station list.

    python benchmarks/report_a5.py [STATIONS_CSV] [--out DIR]

Loads the observed source (``comparison.load_source`` on the road's ``stations.csv``: the
loop detectors' 1-min data, their aggregation, clock and reconstruction), writes the
report to ``DIR`` (default ``results/report-a5``) and prints each congested region, the
wave speed and the capacity drops, with the seconds each step took.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from comparison import analyse, load_source, write_report
from mchca import MchcaError, publish_dir

A5_STATIONS = (
    Path(__file__).resolve().parents[1].parent
    / "shared"
    / "observed"
    / "A5S_2001_06_11"
    / "stations.csv"
)
"""Where a checkout finds the A5 set: ../shared/observed beside the repository."""


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stations", nargs="?", type=Path, default=A5_STATIONS)
    parser.add_argument("--out", type=Path, default=Path("results/report-a5"))
    args = parser.parse_args(argv)
    started = time.perf_counter()
    try:
        source = load_source(args.stations)
        loaded = time.perf_counter()
        analysis = analyse([source])
        analysed = time.perf_counter()
        with publish_dir(args.out, replace=True) as staging:
            write_report(analysis, staging, title=f"Observed: {source.name}")
    except MchcaError as err:
        sys.stderr.write(f"{err}\n")
        return 2
    done = time.perf_counter()
    facts = analysis.facts[source.name]
    out = sys.stdout
    out.write(f"load {loaded - started:.1f} s, analyse {analysed - loaded:.1f} s, ")
    out.write(f"report {done - analysed:.1f} s -> {args.out / 'report.html'}\n")
    for station, reason in source.left_out.items():
        out.write(f"left out {station}: {reason}\n")
    for number, r in enumerate(facts.regions, start=1):
        out.write(
            f"region {number}: head km {r.head_m / 1e3:.2f}, tail to km {r.tail_min_m / 1e3:.2f}, "
            f"{r.start_min:g}-{r.end_min:g} min, extent {r.extent_max_m / 1e3:.1f} km, "
            f"tail {r.tail_speed_km_h:.1f} km/h, delay {r.delay_veh_h:.0f} veh h\n"
        )
    if facts.waves is not None:
        w = facts.waves
        out.write(
            f"wave speed {w.median_km_h:.1f} ± {w.stderr_km_h:.1f} km/h over {w.n_pairs} pairs\n"
        )
    for d in facts.discharges:
        out.write(
            f"region {d.region + 1} at {d.station}: capacity {d.capacity_veh_h:.0f}, discharge "
            f"{d.discharge_veh_h:.0f} veh/h, drop {d.drop_pct:.1f} %\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
