"""``mchca report``: compare finished runs and observed data, and write the report."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mchca import OptionError
from mchca.cli.options import add_force, claimed_out, input_file, out_dir, run_dir_or_file
from mchca.cli.parser import examples, help_formatter

if TYPE_CHECKING:
    import argparse

    from mchca.cli.parser import Commands


def add_command(commands: Commands) -> None:
    """``mchca report``."""
    report = commands.add_parser(
        "report",
        help="compare finished runs and observed data, and write the report",
        formatter_class=help_formatter,
        epilog=examples(
            "mchca report results/ca results/sumo --out results/report",
            "mchca report results/ca observed.csv --out results/vs-observed",
            "mchca report d07_text_station_5min_2024_05_01.txt results/ca "
            "--pems-stations stations.csv --topology my.toml --out results/vs-pems",
        ),
    )
    report.add_argument(
        "sources",
        nargs="+",
        type=run_dir_or_file,
        metavar="SOURCE",
        help="run directories or CSV files",
    )
    report.add_argument("--out", type=out_dir, default=Path("results/report"))
    add_force(report)
    report.add_argument(
        "--topology",
        type=input_file("topology file"),
        default=None,
        help="topology whose road, schedule and expectations the sources are judged against "
        "(default: the one the first run carries)",
    )
    report.add_argument(
        "--pems-stations",
        type=input_file("PeMS station map"),
        default=None,
        metavar="MAP.csv",
        help="read PeMS station_5min files among the sources; MAP.csv gives "
        "station,detector,position_m[,lanes] for the stations to use",
    )
    report.add_argument(
        "--effective-vehicle-length",
        type=float,
        default=None,
        metavar="M",
        help="effective vehicle length (m) for density from PeMS occupancy "
        "(default 6.7 m: a car plus a loop detector)",
    )
    report.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> None:
    from comparison import read_station_map, report_from_sources  # noqa: PLC0415 - keeps --help fast

    stations = None
    if args.pems_stations is not None:
        stations = read_station_map(args.pems_stations, args.effective_vehicle_length)
    elif args.effective_vehicle_length is not None:
        msg = "--effective-vehicle-length applies only with --pems-stations"
        raise OptionError(msg)
    with claimed_out(args, [*args.sources, args.topology, args.pems_stations]):
        report = report_from_sources(
            args.sources,
            out_dir=args.out,
            topology_path=args.topology,
            stations=stations,
            replace=args.force,
        )
    sys.stdout.write(f"report: {report}\n")
