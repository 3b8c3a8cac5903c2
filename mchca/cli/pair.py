"""``mchca pair``: the CA and SUMO on one topology, compared in a report."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from mchca.cli.options import (
    add_car_following,
    add_match,
    add_study_options,
    claimed_out,
    parse_sets,
    variant_names,
)
from mchca.cli.parser import examples, help_formatter

if TYPE_CHECKING:
    import argparse

    from mchca.cli.parser import CommandParser, Commands


def add_command(commands: Commands) -> None:
    """``mchca pair``."""
    pair = commands.add_parser(
        "pair",
        help="run the CA and SUMO on one topology and compare them",
        formatter_class=help_formatter,
        epilog=examples(
            "mchca pair --out results/pair",
            "mchca pair --variant no_toll --out results/no-toll",
        ),
    )
    pair.add_options_on_use(_add_options)


def _add_options(pair: CommandParser) -> None:
    add_study_options(pair, "results/pair")
    add_car_following(pair)
    add_match(pair, "capacity")
    pair.add_argument(
        "--variant",
        default=None,
        help=f"a ready what-if of the topology: {variant_names()} (where they "
        "apply; docs/report.md, docs/events.md)",
    )
    pair.set_defaults(func=_pair)


def _pair(args: argparse.Namespace) -> None:
    from comparison import run_pair  # noqa: PLC0415 - keeps --help fast

    with claimed_out(args, [args.topology]):
        report = run_pair(
            topology_path=args.topology,
            overrides=parse_sets(args.sets),
            out_dir=args.out,
            seed=args.seed,
            car_following=args.car_following,
            variant=args.variant,
            progress=not args.quiet,
            replace=args.force,
            match=args.match,
        )
    sys.stdout.write(f"report: {report}\n")
