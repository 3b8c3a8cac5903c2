"""``mchca sumo``: build and run the SUMO twin of a topology."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from mchca.cli.options import (
    add_car_following,
    add_match,
    add_study_options,
    claimed_out,
    load_topology_option,
    parse_sets,
)
from mchca.cli.parser import examples, help_formatter

if TYPE_CHECKING:
    import argparse

    from mchca.cli.parser import CommandParser, Commands


def add_command(commands: Commands) -> None:
    """``mchca sumo``."""
    sumo = commands.add_parser(
        "sumo",
        help="build and run the SUMO twin of a topology",
        formatter_class=help_formatter,
        epilog=examples(
            "mchca sumo",
            "mchca sumo --topology study.toml --car-following idm --out results/sumo-idm",
        ),
    )
    sumo.add_options_on_use(_add_options)


def _add_options(sumo: CommandParser) -> None:
    add_study_options(sumo, "results/sumo")
    add_car_following(sumo)
    add_match(sumo, "none")
    sumo.set_defaults(func=_sumo)


def _sumo(args: argparse.Namespace) -> None:
    from sumo_net import run_sumo_twin  # noqa: PLC0415 - keeps --help fast

    overrides = parse_sets(args.sets)
    topology = load_topology_option(args, overrides, sumo_twin=True)
    options = {
        "topology": str(args.topology or "<default>"),
        "set": overrides,
        "car_following": args.car_following,
        "match": args.match,
    }
    with claimed_out(args, [args.topology]):
        out = run_sumo_twin(
            topology,
            args.out,
            match=args.match,
            measure=False,
            seed=args.seed,
            car_following=args.car_following,
            progress=not args.quiet,
            options=options,
            replace=args.force,
        )
    sys.stdout.write(f"wrote {out}/detectors.csv, run.json and the SUMO files in {out}/sumo/\n")
