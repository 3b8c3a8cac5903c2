"""``mchca report``: compare finished runs and observed data, and write the report."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mchca.cli.observed import add_clock_options, observed_options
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
            "mchca report A9/stations.csv --t0 05:00 --interval 5 --out results/a9",
            "mchca report day1/stations.csv+day2/stations.csv --out results/two-days",
        ),
    )
    report.add_argument(
        "sources",
        nargs="+",
        type=_sources,
        metavar="SOURCE",
        help="run directories, detector CSVs, station tables of loop files or PeMS files; "
        "several days of one observed source joined by + (DAY1.csv+DAY2.csv)",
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
    add_clock_options(report)
    report.add_argument(
        "--interval",
        type=float,
        default=None,
        metavar="MIN",
        help="interval (min) observed data are aggregated to (default 5; with runs among the "
        "sources, the runs' detector interval, which this must then equal)",
    )
    report.set_defaults(func=_report)


def _sources(text: str) -> Path:
    """An argparse type: a source whose every part is a run directory or a regular file."""
    from comparison import day_paths  # noqa: PLC0415 - keeps --help fast

    for part in day_paths(Path(text)):
        run_dir_or_file(str(part))
    return Path(text)


def _report(args: argparse.Namespace) -> None:
    from comparison import day_paths, report_from_sources  # noqa: PLC0415 - keeps --help fast

    options = observed_options(args, interval_min=args.interval)
    inputs = [*(part for source in args.sources for part in day_paths(source)), args.topology]
    with claimed_out(args, [*inputs, args.pems_stations]):
        report = report_from_sources(
            args.sources,
            out_dir=args.out,
            topology_path=args.topology,
            stations=options.stations,
            replace=args.force,
            observed=options,
        )
    sys.stdout.write(f"report: {report}\n")
