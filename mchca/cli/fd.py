"""``mchca fd``: a fundamental diagram measured on a periodic one-lane ring."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from mchca import OptionError
from mchca.cli.options import add_force, claimed_out, out_dir, seed
from mchca.cli.parser import examples, help_formatter

if TYPE_CHECKING:
    import argparse

    from mchca.cli.parser import Commands


def add_command(commands: Commands) -> None:
    """``mchca fd``."""
    fd = commands.add_parser(
        "fd",
        help="measure a fundamental diagram on a ring",
        formatter_class=help_formatter,
        description="Periodic one-lane ring at each density; writes fd.csv (veh/cell, "
        "veh/cell/step, cells/step) and fd.png.",
        epilog=examples(
            "mchca fd --length 1000 --vmax 5 --R 0.2 --alpha 0.75 --densities 0.05,0.1,0.2,0.4",
            "mchca fd --vmax 1 --R 0.5 --alpha 1 --densities 0.1,0.3,0.5 --out results/fd1",
        ),
    )
    fd.add_argument("--lanes", type=int, default=1, help="lanes (only 1)")
    fd.add_argument("--length", type=int, default=1000, metavar="CELLS", help="ring cells")
    fd.add_argument("--vmax", type=int, default=5, help="top speed, cells/step")
    fd.add_argument("--R", type=float, default=0.2, help="randomisation probability")
    fd.add_argument("--alpha", type=float, default=0.75, help="anticipation strength")
    fd.add_argument(
        "--densities",
        default="0.02,0.05,0.08,0.1,0.12,0.15,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9",
        help="comma-separated densities, veh/cell",
    )
    fd.add_argument("--steps", type=int, default=5000, help="measured steps per density")
    fd.add_argument("--warmup", type=int, default=2000, help="discarded steps per density")
    fd.add_argument("--seed", type=seed, default=1, help="random seed")
    fd.add_argument("--update", choices=("ordered", "parallel"), default="ordered")
    fd.add_argument("--out", type=out_dir, default=Path("results/fd"), help="output directory")
    fd.add_argument("--quiet", action="store_true", help="no progress bar")
    add_force(fd)
    fd.set_defaults(func=_fd)


def _densities(text: str) -> list[float]:
    """``--densities``: comma-separated densities, each strictly between 0 and 1 veh/cell."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        msg = f"--densities {text!r}: expected comma-separated numbers, e.g. 0.05,0.1,0.2"
        raise OptionError(msg) from None
    if not values or any(not 0 < v < 1 for v in values):
        msg = f"--densities {text!r}: each density must lie strictly between 0 and 1 veh/cell"
        raise OptionError(msg)
    return values


def _fd(args: argparse.Namespace) -> None:
    if args.lanes != 1:
        msg = "--lanes: only one-lane rings are measured by 'mchca fd' (use --lanes 1)"
        raise OptionError(msg)
    with claimed_out(args, []):
        _measure_and_write(args)


def _measure_and_write(args: argparse.Namespace) -> None:
    from mchca import fundamental_diagram, write_fd  # noqa: PLC0415 - keeps --help fast

    started = time.perf_counter()
    table = fundamental_diagram(
        length=args.length,
        vmax=args.vmax,
        R=args.R,
        alpha=args.alpha,
        densities=_densities(args.densities),
        steps=args.steps,
        warmup=args.warmup,
        seed=args.seed,
        update=args.update,
        progress=not args.quiet,
    )
    options = {k: v for k, v in vars(args).items() if k not in {"func", "out", "quiet", "force"}}
    wall = time.perf_counter() - started
    out = write_fd(table, args.out, options=options, replace=args.force, wall_seconds=wall)
    sys.stdout.write(f"wrote {out}/fd.csv and {out}/fd.png\n")
