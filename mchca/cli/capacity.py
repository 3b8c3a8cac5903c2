"""``mchca capacity``: every bottleneck's capacity and the fundamental diagram, both models."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from mchca.cli.options import add_force, claimed_out, input_file, load_topology_option, out_dir
from mchca.cli.parser import examples, help_formatter

if TYPE_CHECKING:
    import argparse

    from mchca.cli.parser import Commands


def add_command(commands: Commands) -> None:
    """``mchca capacity``."""
    capacity = commands.add_parser(
        "capacity",
        help="measure every bottleneck's capacity and the fundamental diagram in both models",
        formatter_class=help_formatter,
        description="Queue discharge at every lane drop, merge, speed limit and toll, on short "
        "cut-outs; writes capacity.csv, fd.csv and fd.png into --out.",
        epilog=examples("mchca capacity", "mchca capacity --topology study.toml --out cap"),
    )
    capacity.add_argument(
        "--topology", metavar="FILE", type=input_file("topology file"), help="topology TOML file"
    )
    capacity.add_argument("--out", type=out_dir, default=Path("results/capacity"))
    capacity.add_argument("--quiet", action="store_true", help="no progress messages")
    add_force(capacity)
    capacity.set_defaults(func=_capacity)


def _capacity(args: argparse.Namespace) -> None:
    from comparison import measure_capacities, write_capacities  # noqa: PLC0415 - keeps --help fast

    topology = load_topology_option(args, {}, sumo_twin=True)
    with claimed_out(args, [args.topology]):
        out = write_capacities(measure_capacities(topology), args.out, replace=args.force)
    sys.stdout.write(f"wrote {out}/capacity.csv, fd.csv and fd.png\n")
