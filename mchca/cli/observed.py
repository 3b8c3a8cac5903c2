"""``mchca observed``: observed detector data on their own (the space-time reconstruction).

Also the options every command that reads observed data shares (clock, interval, PeMS map).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mchca import OptionError
from mchca.cli.options import add_force, input_file, out_dir
from mchca.cli.parser import examples, help_formatter

if TYPE_CHECKING:
    import argparse

    from comparison import ObservedOptions
    from mchca.cli.parser import Commands


def add_clock_options(parser: argparse.ArgumentParser) -> None:
    """``--t0 HH:MM``, ``--pems-stations MAP.csv`` and ``--effective-vehicle-length M``."""
    parser.add_argument(
        "--t0",
        default=None,
        metavar="HH:MM",
        help="clock time of minute 0 (default: the first minute of loop or PeMS data; a "
        "detector CSV's minutes are kept and this names their clock)",
    )
    parser.add_argument(
        "--pems-stations",
        type=input_file("PeMS station map"),
        default=None,
        metavar="MAP.csv",
        help="read PeMS station_5min files among the sources; MAP.csv gives "
        "station,detector,position_m[,lanes] for the stations to use",
    )
    parser.add_argument(
        "--effective-vehicle-length",
        type=float,
        default=None,
        metavar="M",
        help="effective vehicle length (m) for density from PeMS occupancy "
        "(default 6.7 m: a car plus a loop detector)",
    )


def observed_options(
    args: argparse.Namespace, *, interval_min: float | None = None
) -> ObservedOptions:
    """The observed-data options of a parsed command line."""
    from comparison import (  # noqa: PLC0415
        ObservedOptions,
        parse_clock,
        read_station_map,
    )

    stations = None
    if args.pems_stations is not None:
        stations = read_station_map(args.pems_stations, args.effective_vehicle_length)
    elif args.effective_vehicle_length is not None:
        msg = "--effective-vehicle-length applies only with --pems-stations"
        raise OptionError(msg)
    window = None
    if getattr(args, "start", None) is not None or getattr(args, "end", None) is not None:
        if args.start is None or args.end is None:
            msg = "--from and --to go together"
            raise OptionError(msg)
        window = (parse_clock(args.start, "from"), parse_clock(args.end, "to"))
        if window[1] <= window[0]:
            msg = f"--to {args.end} is not after --from {args.start}"
            raise OptionError(msg)
    return ObservedOptions(
        stations=stations,
        t0_min=None if args.t0 is None else parse_clock(args.t0, "t0"),
        interval_min=interval_min,
        window_min=window,
    )


def add_command(commands: Commands) -> None:
    """``mchca observed reconstruct``."""
    observed = commands.add_parser(
        "observed",
        help="observed detector data on their own: the space-time reconstruction",
        formatter_class=help_formatter,
        epilog=examples("mchca observed reconstruct A9/stations.csv --out results/a9"),
    )
    actions = observed.add_subparsers(dest="action", required=True)
    rebuild = actions.add_parser(
        "reconstruct",
        help="the adaptive-smoothing space-time field of observed data (spacetime.npz + PNG)",
        formatter_class=help_formatter,
        description="Reconstruct speed and density between the stations of observed data "
        "by adaptive smoothing (Treiber and Helbing) on the models' 100 m x 1 min grid; "
        "write spacetime.npz (the arrays a run writes) and spacetime.png.",
        epilog=examples(
            "mchca observed reconstruct ../shared/observed/A9South_1998_10_29/stations.csv "
            "--out results/a9",
            "mchca observed reconstruct A5/stations.csv --from 06:00 --to 11:00 --out results/a5",
            "mchca observed reconstruct observed.csv --t0 05:00 --out results/obs",
            "mchca observed reconstruct d07_station_5min.txt --pems-stations map.csv "
            "--out results/pems",
        ),
    )
    rebuild.add_argument(
        "source",
        type=Path,
        metavar="OBS",
        help="a station table of loop files, a detector CSV, or a PeMS file (with its map)",
    )
    add_clock_options(rebuild)
    rebuild.add_argument("--from", dest="start", default=None, metavar="HH:MM")
    rebuild.add_argument("--to", dest="end", default=None, metavar="HH:MM")
    rebuild.add_argument("--out", type=out_dir, required=True)
    add_force(rebuild)
    rebuild.set_defaults(func=_reconstruct)


def _reconstruct(args: argparse.Namespace) -> None:
    import dataclasses  # noqa: PLC0415 - keeps --help fast

    from comparison import read_observed, write_reconstruction  # noqa: PLC0415

    options = observed_options(args)
    # The field is made from the data's own interval: no aggregation.
    data = read_observed(args.source, dataclasses.replace(options, interval_min=1.0))
    written = write_reconstruction(data, args.out, replace=args.force)
    for detector, reason in data.left_out.items():
        sys.stdout.write(f"left out: {detector}: {reason}\n")
    sys.stdout.write(f"reconstruction: {written}\n")
