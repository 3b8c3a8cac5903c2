"""``mchca run``: the cellular automaton on a topology."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from mchca.cli import gc_tuning
from mchca.cli.options import add_study_options, claimed_out, load_topology_option, parse_sets
from mchca.cli.parser import examples, help_formatter

if TYPE_CHECKING:
    import argparse

    from mchca.cli.parser import Commands


def add_command(commands: Commands) -> None:
    """``mchca run``."""
    run = commands.add_parser(
        "run",
        help="run the cellular automaton on a topology",
        formatter_class=help_formatter,
        description="Warm-up, then the demand schedule; writes detectors.csv, run.json and "
        "spacetime.npz into --out.",
        epilog=examples(
            "mchca run",
            "mchca run --topology study.toml --seed 7 --out results/s7",
            "mchca run --set model.update=parallel --set demand.warmup=20000",
        ),
    )
    add_study_options(run, "results/ca")
    run.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> None:
    # The libraries and the topology loaded first live as long as the run.
    with gc_tuning.loading_uncollected():
        from mchca import run_study_columns  # noqa: PLC0415 - keeps --help fast

        overrides = parse_sets(args.sets)
        topology = load_topology_option(args, overrides)
    with gc_tuning.unfrozen_after(), claimed_out(args, [args.topology]):
        options = {"topology": str(args.topology or "<default>"), "set": overrides}
        record = run_study_columns(
            topology, seed=args.seed, progress=not args.quiet, options=options, encode_grid=True
        )
        out = record.write(args.out, replace=args.force)  # pandas is never loaded
    sys.stdout.write(f"wrote {out}/detectors.csv, run.json, spacetime.npz\n")
