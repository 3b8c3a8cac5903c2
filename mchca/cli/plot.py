"""``mchca plot``: paper-style figures from a finished run."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from mchca import OptionError
from mchca.cli.options import claimed_out, out_dir, run_dir
from mchca.cli.parser import examples, help_formatter

if TYPE_CHECKING:
    import argparse

    from mchca.cli.parser import Commands


def add_command(commands: Commands) -> None:
    """``mchca plot``."""
    plot = commands.add_parser(
        "plot",
        help="paper-style figures from a finished run",
        formatter_class=help_formatter,
        epilog=examples("mchca plot results/ca", "mchca plot results/ca --detectors D15,D17"),
    )
    plot.add_argument("dir", type=run_dir, metavar="DIR", help="a run directory (mchca run/sumo)")
    plot.add_argument(
        "--detectors",
        default="",
        help="detectors for the density figure (default: D1,D10,D15,D17 where the run has "
        "them, else its first four)",
    )
    plot.add_argument("--out", type=out_dir, default=None, help="where to write (default: DIR)")
    plot.set_defaults(func=_plot)


def _plot(args: argparse.Namespace) -> None:
    from mchca import plot_run  # noqa: PLC0415 - keeps --help fast (matplotlib)

    detectors = [d.strip() for d in args.detectors.split(",") if d.strip()]
    if args.detectors.strip() and not detectors:
        msg = f"--detectors {args.detectors!r}: name detectors separated by commas, e.g. D1,D10"
        raise OptionError(msg)
    target = args.out if args.out is not None else args.dir
    with claimed_out(args, [], out=target, adding=True):
        written = plot_run(args.dir, detectors=detectors, out_dir=args.out)
    for path in written:
        sys.stdout.write(f"wrote {path}\n")
