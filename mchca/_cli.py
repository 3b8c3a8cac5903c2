"""The ``mchca`` command: a thin layer over the Python API.

Every fault a user can cause (a bad topology file, option or path) ends with one line on
stderr and exit status 2; outputs are staged and only appear when complete.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from mchca._errors import MchcaError, OptionError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from mchca._topology import Topology

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit status 2."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(EXIT_USAGE)


def _formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


def _examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def _parse_sets(pairs: Sequence[str]) -> dict[str, str]:
    overrides: dict[str, str] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            msg = f"--set {pair!r}: expected KEY=VALUE, e.g. --set model.R=0.3"
            raise OptionError(msg)
        overrides[key.strip()] = value.strip()
    return overrides


def _add_study_options(parser: argparse.ArgumentParser, default_out: str) -> None:
    parser.add_argument(
        "--topology",
        metavar="FILE",
        type=Path,
        help="topology TOML file (default: the packaged Mexico City-Cuernavaca highway)",
    )
    parser.add_argument("--seed", type=int, default=1, help="random seed (default: 1)")
    parser.add_argument(
        "--out", type=Path, default=Path(default_out), help=f"output directory ({default_out})"
    )
    parser.add_argument(
        "--set",
        dest="sets",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="override a topology or model entry, e.g. model.R=0.3 or demand.warmup=5000",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")


def _add_car_following(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--car-following",
        choices=("krauss", "nasch", "idm"),
        default="krauss",
        help="SUMO car-following model (default: krauss)",
    )


def _add_match(parser: argparse.ArgumentParser, default: str) -> None:
    parser.add_argument(
        "--match",
        choices=("capacity", "none"),
        default=default,
        help="capacity: calibrate SUMO's lane-drop/merge discharge to the CA's first "
        f"(cached); none: the literal twin (default: {default})",
    )


def _load(args: argparse.Namespace, overrides: dict[str, str]) -> Topology:
    from mchca._topology import load_topology  # noqa: PLC0415 - keeps --help fast

    return load_topology(args.topology, overrides)


def _cmd_topology_check(args: argparse.Namespace) -> None:
    from mchca._summary import topology_summary  # noqa: PLC0415
    from mchca._topology import load_topology  # noqa: PLC0415

    topology = load_topology(args.file)
    sys.stdout.write(topology_summary(topology, str(args.file)) + "\n")


def _cmd_run(args: argparse.Namespace) -> None:
    from mchca._study import run_study, write_study  # noqa: PLC0415

    overrides = _parse_sets(args.sets)
    topology = _load(args, overrides)
    options = {"topology": str(args.topology or "<default>"), "set": overrides}
    result = run_study(topology, seed=args.seed, progress=not args.quiet, options=options)
    out = write_study(result, args.out)
    sys.stdout.write(f"wrote {out}/detectors.csv, run.json, spacetime.npz\n")


def _float_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        msg = f"--densities {text!r}: expected comma-separated numbers, e.g. 0.05,0.1,0.2"
        raise OptionError(msg) from None
    if not values or any(not 0 < v < 1 for v in values):
        msg = f"--densities {text!r}: each density must lie strictly between 0 and 1 veh/cell"
        raise OptionError(msg)
    return values


def _cmd_fd(args: argparse.Namespace) -> None:
    from mchca._fd import fundamental_diagram, write_fd  # noqa: PLC0415

    if args.lanes != 1:
        msg = "--lanes: only one-lane rings are measured by 'mchca fd' (use --lanes 1)"
        raise OptionError(msg)
    table = fundamental_diagram(
        length=args.length,
        vmax=args.vmax,
        R=args.R,
        alpha=args.alpha,
        densities=_float_list(args.densities),
        steps=args.steps,
        warmup=args.warmup,
        seed=args.seed,
        update=args.update,
        progress=not args.quiet,
    )
    out = write_fd(table, args.out, options=vars(args))
    sys.stdout.write(f"wrote {out}/fd.csv and {out}/fd.png\n")


def _cmd_plot(args: argparse.Namespace) -> None:
    from mchca._plot import plot_run  # noqa: PLC0415

    detectors = [d.strip() for d in args.detectors.split(",") if d.strip()]
    written = plot_run(args.dir, detectors=detectors, out_dir=args.out)
    for path in written:
        sys.stdout.write(f"wrote {path}\n")


def _cmd_sumo(args: argparse.Namespace) -> None:
    from sumo_net import run_sumo_twin  # noqa: PLC0415

    overrides = _parse_sets(args.sets)
    topology = _load(args, overrides)
    options = {
        "topology": str(args.topology or "<default>"),
        "set": overrides,
        "car_following": args.car_following,
        "match": args.match,
    }
    out = run_sumo_twin(
        topology,
        args.out,
        match=args.match,
        measure=False,
        seed=args.seed,
        car_following=args.car_following,
        progress=not args.quiet,
        options=options,
    )
    sys.stdout.write(f"wrote {out}/detectors.csv, run.json and the SUMO files in {out}/sumo/\n")


def _cmd_pair(args: argparse.Namespace) -> None:
    from comparison import run_pair  # noqa: PLC0415

    overrides = _parse_sets(args.sets)
    report = run_pair(
        topology_path=args.topology,
        overrides=overrides,
        out_dir=args.out,
        seed=args.seed,
        car_following=args.car_following,
        variant=args.variant,
        progress=not args.quiet,
        match=args.match,
    )
    sys.stdout.write(f"report: {report}\n")


def _cmd_capacity(args: argparse.Namespace) -> None:
    from comparison import measure_capacities, write_capacities  # noqa: PLC0415

    topology = _load(args, {})
    out = write_capacities(measure_capacities(topology), args.out)
    sys.stdout.write(f"wrote {out}/capacity.csv, fd.csv and fd.png\n")


def _cmd_report(args: argparse.Namespace) -> None:
    from comparison import report_from_sources  # noqa: PLC0415

    report = report_from_sources(args.sources, out_dir=args.out, topology_path=args.topology)
    sys.stdout.write(f"report: {report}\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``mchca`` argument parser (exposed for documentation and tests)."""
    parser = _Parser(
        prog="mchca",
        formatter_class=_formatter,
        description=textwrap.dedent(
            """\
            Highway traffic studies with the multi-lane variable-anticipation cellular
            automaton (del Rio & Larraga), its SUMO twin, and their comparison."""
        ),
        epilog=_examples(
            "mchca run                      # the default Mexico City-Cuernavaca study",
            "mchca topology check my.toml   # validate a topology file",
            "mchca pair --out results/pair  # CA and SUMO side by side, with a report",
        ),
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    topo = sub.add_parser(
        "topology",
        help="work with topology files",
        formatter_class=_formatter,
        epilog=_examples("mchca topology check mchca/data/example_toll.toml"),
    )
    topo_sub = topo.add_subparsers(dest="topology_command", required=True, parser_class=_Parser)
    check = topo_sub.add_parser(
        "check",
        help="validate a topology file and print its summary",
        formatter_class=_formatter,
        epilog=_examples("mchca topology check study.toml"),
    )
    check.add_argument("file", type=Path, metavar="FILE", help="topology TOML file")
    check.set_defaults(func=_cmd_topology_check)

    run = sub.add_parser(
        "run",
        help="run the cellular automaton on a topology",
        formatter_class=_formatter,
        description="Warm-up, then the demand schedule; writes detectors.csv, run.json and "
        "spacetime.npz into --out.",
        epilog=_examples(
            "mchca run",
            "mchca run --topology study.toml --seed 7 --out results/s7",
            "mchca run --set model.update=parallel --set demand.warmup=20000",
        ),
    )
    _add_study_options(run, "results/ca")
    run.set_defaults(func=_cmd_run)

    fd = sub.add_parser(
        "fd",
        help="measure a fundamental diagram on a ring",
        formatter_class=_formatter,
        description="Periodic one-lane ring at each density; writes fd.csv (veh/cell, "
        "veh/cell/step, cells/step) and fd.png.",
        epilog=_examples(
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
    fd.add_argument("--seed", type=int, default=1, help="random seed")
    fd.add_argument("--update", choices=("ordered", "parallel"), default="ordered")
    fd.add_argument("--out", type=Path, default=Path("results/fd"), help="output directory")
    fd.add_argument("--quiet", action="store_true", help="no progress bar")
    fd.set_defaults(func=_cmd_fd)

    plot = sub.add_parser(
        "plot",
        help="paper-style figures from a finished run",
        formatter_class=_formatter,
        epilog=_examples("mchca plot results/ca", "mchca plot results/ca --detectors D15,D17"),
    )
    plot.add_argument("dir", type=Path, metavar="DIR", help="a run directory (mchca run/sumo)")
    plot.add_argument(
        "--detectors", default="D1,D10,D15,D17", help="detectors for the density figure"
    )
    plot.add_argument("--out", type=Path, default=None, help="where to write (default: DIR)")
    plot.set_defaults(func=_cmd_plot)

    sumo = sub.add_parser(
        "sumo",
        help="build and run the SUMO twin of a topology",
        formatter_class=_formatter,
        epilog=_examples(
            "mchca sumo",
            "mchca sumo --topology study.toml --car-following idm --out results/sumo-idm",
        ),
    )
    _add_study_options(sumo, "results/sumo")
    _add_car_following(sumo)
    _add_match(sumo, "none")
    sumo.set_defaults(func=_cmd_sumo)

    pair = sub.add_parser(
        "pair",
        help="run the CA and SUMO on one topology and compare them",
        formatter_class=_formatter,
        epilog=_examples(
            "mchca pair --out results/pair",
            "mchca pair --variant no_toll --out results/no-toll",
        ),
    )
    _add_study_options(pair, "results/pair")
    _add_car_following(pair)
    _add_match(pair, "capacity")
    pair.add_argument(
        "--variant",
        default=None,
        help="a ready what-if of the topology: no_toll or extra_lane",
    )
    pair.set_defaults(func=_cmd_pair)

    capacity = sub.add_parser(
        "capacity",
        help="measure every bottleneck's capacity and the fundamental diagram in both models",
        formatter_class=_formatter,
        description="Queue discharge at every lane drop, merge, speed limit and toll, on short "
        "cut-outs; writes capacity.csv, fd.csv and fd.png into --out.",
        epilog=_examples("mchca capacity", "mchca capacity --topology study.toml --out cap"),
    )
    capacity.add_argument("--topology", metavar="FILE", type=Path, help="topology TOML file")
    capacity.add_argument("--out", type=Path, default=Path("results/capacity"))
    capacity.set_defaults(func=_cmd_capacity)

    report = sub.add_parser(
        "report",
        help="compare finished runs and observed data, and write the report",
        formatter_class=_formatter,
        epilog=_examples(
            "mchca report results/ca results/sumo --out results/report",
            "mchca report results/ca observed.csv --out results/vs-observed",
        ),
    )
    report.add_argument(
        "sources", nargs="+", type=Path, metavar="SOURCE", help="run directories or CSV files"
    )
    report.add_argument("--out", type=Path, default=Path("results/report"))
    report.add_argument("--topology", type=Path, default=None, help="topology for the schematic")
    report.set_defaults(func=_cmd_report)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mchca`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except MchcaError as err:
        sys.stderr.write(f"mchca {args.command}: error: {err}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        sys.stderr.write("mchca: interrupted; no output was written\n")
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
