"""Where a SUMO twin run's time goes, against a bare ``sumo`` run of the same files.

    .venv/bin/python benchmarks/sumo_profile.py                            # the default study
    .venv/bin/python benchmarks/sumo_profile.py --minutes 30 --warmup 1800 # a few minutes
    .venv/bin/python benchmarks/sumo_profile.py --minutes 30 --no-per-kind # fewer runs

Writes the twin's files once (``write_sumo_files``) and times, on them:

1. bare ``sumo -c road.sumocfg`` with all the twin's outputs (the FCD options added on the
   command line, as the twin does), and with none (a copy of the .sumocfg without the
   detectors' additional file, tripinfo and statistics outputs, and no FCD);
2. with ``--per-kind``, one bare run per output kind with only that kind removed;
3. a bare run that only loads the files (``--end 1``);
4. a minimal libsumo loop (``simulationStep`` and ``vehicle.getIDCount`` once a second, all
   outputs), timed separately for the warm-up and the demand schedule;
5. the twin itself, ``sumo_net.run_sumo_study``.

Vehicle-seconds (vehicle updates at the 1 s step) come from the minimal loop's counts; the
bare runs simulate the same vehicles (same files, same seed). Prints one table and the
ratio of the twin's wall time to the bare run's.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mchca import Topology, read_topology_dict, topology_from_dict
from sumo_net import run_sumo_study
from sumo_net.binaries import ensure_sumo_home, sumo_binary
from sumo_net.output.fcd import fcd_options
from sumo_net.run.study import SumoFiles, write_sumo_files

if TYPE_CHECKING:
    from collections.abc import Iterable

OUTPUT_KINDS: dict[str, tuple[str, ...]] = {
    "detectors": ("additional-files",),
    "fcd": (),  # command-line options, not in the .sumocfg
    "tripinfo": ("tripinfo-output", "tripinfo-output.write-unfinished"),
    "statistics": ("statistic-output",),
}
"""Output kind -> the .sumocfg elements that switch it on."""


def profile_topology(minutes: float | None, warmup: int | None) -> Topology:
    """The packaged default study, its schedule cut to ``minutes`` and its warm-up set."""
    data, source = read_topology_dict(None)
    data = copy.deepcopy(data)
    if minutes is not None:
        periods: list[dict[str, Any]] = []
        left = minutes
        for period in data["demand"]["periods"]:
            if left <= 0:
                break
            take = min(float(period["duration_min"]), left)
            periods.append({**period, "duration_min": take})
            left -= take
        data["demand"]["periods"] = periods
        data.pop("expectations", None)  # they name minutes of the whole schedule
    if warmup is not None:
        data["demand"]["warmup"] = warmup
    return topology_from_dict(data, source, sumo_twin=True)


def variant_config(files: SumoFiles, drop: Iterable[str], name: str) -> Path:
    """A copy of the twin's .sumocfg (beside it) with the elements ``drop`` removed."""
    names = set(drop)
    root = ET.parse(files.config).getroot()  # noqa: S314 - the file written just now
    for section in root:
        for element in list(section):
            if element.tag in names:
                section.remove(element)
    target = files.directory / f"{name}.sumocfg"
    ET.ElementTree(root).write(target, encoding="utf-8", xml_declaration=True)
    return target


def bare_run(files: SumoFiles, config: Path, *, fcd: bool, extra: Iterable[str] = ()) -> float:
    """Wall seconds of one ``sumo -c config`` run (with the twin's FCD options if ``fcd``)."""
    command = [str(sumo_binary("sumo")), "-c", str(config), "--no-warnings", "true", *extra]
    if fcd:
        command += fcd_options(files.directory / "fcd.csv", files.schedule_start_s)
    started = time.perf_counter()
    subprocess.run(command, cwd=files.directory, check=True, capture_output=True)  # noqa: S603
    return time.perf_counter() - started


@dataclass(frozen=True)
class LoopTiming:
    """A minimal libsumo run: load, warm-up and schedule wall times and vehicle-seconds."""

    load_s: float
    warmup_s: float
    demand_s: float
    warmup_vehicle_s: int
    demand_vehicle_s: int

    @property
    def stepping_s(self) -> float:
        """Wall seconds of all the steps."""
        return self.warmup_s + self.demand_s

    @property
    def vehicle_s(self) -> int:
        """Vehicle-seconds of the whole run."""
        return self.warmup_vehicle_s + self.demand_vehicle_s


def libsumo_loop(files: SumoFiles) -> LoopTiming:
    """Step the twin's files through libsumo with all outputs, counting vehicles each step."""
    ensure_sumo_home()
    import libsumo  # noqa: PLC0415 - loaded only for a run

    command = [
        str(sumo_binary("sumo")),
        "-c",
        str(files.config),
        *fcd_options(files.directory / "fcd.csv", files.schedule_start_s),
        "--no-warnings",
        "true",
    ]
    started = time.perf_counter()
    libsumo.start(command)
    loaded = time.perf_counter()
    counts = [0, 0]
    split = loaded
    try:
        for t in range(files.begin_s + 1, files.end_s + 1):
            libsumo.simulationStep()
            counts[t > files.schedule_start_s] += libsumo.vehicle.getIDCount()
            if t == files.schedule_start_s:
                split = time.perf_counter()
        done = time.perf_counter()
    finally:
        libsumo.close()
    return LoopTiming(
        load_s=loaded - started,
        warmup_s=split - loaded,
        demand_s=done - split,
        warmup_vehicle_s=counts[0],
        demand_vehicle_s=counts[1],
    )


@dataclass(frozen=True)
class TwinTiming:
    """The twin's own run: total wall time, its stepping's wall time, its vehicle-seconds."""

    wall_s: float
    stepping_s: float
    vehicle_s: int


def twin_run(topology: Topology, out: Path, seed: int) -> TwinTiming:
    """Run ``sumo_net.run_sumo_study`` into ``out`` and read its timings back."""
    started = time.perf_counter()
    run_sumo_study(topology, out, seed=seed, options={"benchmark": "sumo_profile"})
    wall = time.perf_counter() - started
    info = json.loads((out / "run.json").read_text())
    return TwinTiming(
        wall_s=wall,
        stepping_s=float(info["sumo_wall_seconds"]),
        vehicle_s=int(info["vehicle_updates"]),
    )


def _row(phase: str, seconds: float, total: float, vehicle_s: int | None = None) -> str:
    """One table row: phase, seconds, share of ``total``, vehicle-updates/s."""
    rate = f"{vehicle_s / seconds:,.0f}" if vehicle_s and seconds > 0 else ""
    return f"| {phase} | {seconds:.2f} | {100 * seconds / total:.1f} % | {rate} |"


def main() -> None:
    """Parse the options, run the timings and print the table."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--minutes", type=float, default=None, help="cut the schedule (min)")
    parser.add_argument("--warmup", type=int, default=None, help="demand.warmup (steps)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--per-kind",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="one bare run per output kind with only that kind removed",
    )
    parser.add_argument("--repeat", type=int, default=1, help="rounds; each figure's best")
    parser.add_argument("--keep", type=Path, default=None, help="keep the files here")
    args = parser.parse_args()
    topology = profile_topology(args.minutes, args.warmup)
    with tempfile.TemporaryDirectory() as scratch:
        root = args.keep or Path(scratch)
        started = time.perf_counter()
        files = write_sumo_files(topology, root / "files", seed=args.seed)
        write_s = time.perf_counter() - started
        every = [e for kind in OUTPUT_KINDS.values() for e in kind]
        configs = {
            "all": (files.config, True),
            "none": (variant_config(files, every, "none"), False),
        }
        if args.per_kind:
            for kind, elements in OUTPUT_KINDS.items():
                configs[kind] = (variant_config(files, elements, f"no_{kind}"), kind != "fcd")
        bare: dict[str, float] = {}
        loops: list[LoopTiming] = []
        twins: list[TwinTiming] = []
        for round_ in range(max(1, args.repeat)):  # rounds interleave: drift hits all alike
            for name, (config, fcd) in configs.items():
                seconds = bare_run(files, config, fcd=fcd)
                bare[name] = min(bare.get(name, seconds), seconds)
            seconds = bare_run(files, configs["none"][0], fcd=False, extra=("--end", "1"))
            bare["load"] = min(bare.get("load", seconds), seconds)
            loops.append(libsumo_loop(files))
            twins.append(twin_run(topology, root / f"twin{round_}", args.seed))
    loop = min(loops, key=lambda timing: timing.load_s + timing.stepping_s)
    twin = min(twins, key=lambda timing: timing.wall_s)
    without = {kind: bare[kind] for kind in OUTPUT_KINDS if kind in bare}
    print(f"rounds: {max(1, args.repeat)} (each figure the fastest round's)")
    report(
        topology,
        files,
        args.seed,
        write_s,
        (bare["all"], bare["none"], bare["load"]),
        without,
        loop,
        twin,
    )


def report(  # noqa: PLR0917 - one call, from main
    topology: Topology,
    files: SumoFiles,
    seed: int,
    write_s: float,
    bare: tuple[float, float, float],
    without: dict[str, float],
    loop: LoopTiming,
    twin: TwinTiming,
) -> None:
    """Print the run's description, the table and the twin / bare ratios.

    ``bare``: wall seconds of the bare runs with all outputs, with none, and loading only.
    """
    bare_all, bare_none, bare_load = bare
    vehicle_s = loop.vehicle_s
    total = twin.wall_s
    sim_s = files.end_s - files.begin_s
    warm = files.schedule_start_s - files.begin_s
    print(
        f"default study, schedule {topology.demand.duration_min:g} min, warm-up "
        f"{topology.warmup_steps} steps ({warm} s in SUMO), {sim_s} s simulated, seed {seed}"
    )
    print(f"vehicle-seconds: {vehicle_s:,} (libsumo loop), {twin.vehicle_s:,} (twin's run.json)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average (1 min) at the end: {load:.2f} on {os.cpu_count()} CPUs")
    print()
    print("| phase | seconds | share of twin run | vehicle-updates/s |")
    print("| --- | --- | --- | --- |")
    print(_row("twin run, total (`run_sumo_study`)", total, total, vehicle_s))
    print(_row("  writing the SUMO files (`write_sumo_files`)", write_s, total))
    print(_row("  SUMO loading them (bare, `--end 1`)", bare_load, total))
    stepping = bare_none - bare_load
    print(
        _row("  SUMO's own stepping (bare, no outputs, less loading)", stepping, total, vehicle_s)
    )
    print(_row("  outputs (bare all outputs - bare none)", bare_all - bare_none, total))
    for kind, seconds in without.items():
        print(_row(f"    {kind} (bare all - bare without it)", bare_all - seconds, total))
    overhead = loop.load_s + loop.stepping_s - bare_all
    print(_row("  libsumo call overhead (minimal loop - bare all)", overhead, total))
    python = twin.stepping_s - (loop.load_s + loop.stepping_s)
    print(_row("  twin's per-step Python (twin stepping - minimal loop)", python, total))
    after = total - twin.stepping_s - write_s
    print(_row("  reading outputs, writing the run (rest of the twin)", after, total))
    print(_row("minimal loop: warm-up steps", loop.warmup_s, total, loop.warmup_vehicle_s))
    print(_row("minimal loop: schedule steps", loop.demand_s, total, loop.demand_vehicle_s))
    print(_row("bare sumo, all outputs", bare_all, total, vehicle_s))
    print(_row("bare sumo, no outputs", bare_none, total, vehicle_s))
    print(_row("twin's stepping (`sumo_wall_seconds`)", twin.stepping_s, total, vehicle_s))
    print()
    print(f"twin / bare sumo (all outputs): {total / bare_all:.2f}")
    print(f"twin / bare sumo (no outputs):  {total / bare_none:.2f}")


if __name__ == "__main__":
    main()
