"""``mchca topology check``: validate a topology file and print its summary."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from mchca.cli.options import input_file
from mchca.cli.parser import CommandParser, examples, help_formatter

if TYPE_CHECKING:
    import argparse

    from mchca.cli.parser import Commands


def add_command(commands: Commands) -> None:
    """``mchca topology`` and its subcommand ``check``."""
    topology = commands.add_parser(
        "topology",
        help="work with topology files",
        formatter_class=help_formatter,
        epilog=examples("mchca topology check mchca/data/example_toll.toml"),
    )
    actions = topology.add_subparsers(
        dest="topology_command", required=True, parser_class=CommandParser
    )
    check = actions.add_parser(
        "check",
        help="validate a topology file and print its summary",
        formatter_class=help_formatter,
        epilog=examples("mchca topology check study.toml"),
    )
    check.add_argument(
        "file", type=input_file("topology file"), metavar="FILE", help="topology TOML file"
    )
    check.set_defaults(func=_check)


def _check(args: argparse.Namespace) -> None:
    from mchca import load_topology, topology_summary  # noqa: PLC0415 - keeps --help fast

    topology = load_topology(args.file, sumo_twin=True)
    sys.stdout.write(topology_summary(topology, str(args.file)) + "\n")
