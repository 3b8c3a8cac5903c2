"""The ``mchca`` command: a thin layer over the Python API.

Every fault a user can cause (a bad topology file, option or path) ends with one line on
stderr and exit status 2; outputs are staged and only appear when complete.
"""

from __future__ import annotations

import argparse
import atexit
import gc
import sys
import textwrap
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TypeVar

from mchca import MchcaError, OptionError, OutputExistsError, TopologyError

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from mchca import Topology

EXIT_USAGE = 2
EXIT_RUNS_FAILED = 1
"""Exit status of an ensemble or sweep in which some run failed."""

_T = TypeVar("_T")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit status 2."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(EXIT_USAGE)


if TYPE_CHECKING:
    _Commands = argparse._SubParsersAction["_Parser"]  # noqa: SLF001 - argparse's own type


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


def _out_dir(text: str) -> Path:
    """``--out``: a directory path; an empty one would mean the working directory."""
    if not text.strip():
        msg = "an empty path; name a directory, e.g. --out results/run1"
        raise argparse.ArgumentTypeError(msg)
    return Path(text)


def _seed(text: str) -> int:
    """A ``--seed`` value: a whole number from 0 to 2**63 - 1 (argparse reports the error)."""
    try:
        seed = int(text)
    except ValueError:
        msg = f"expected a whole number from 0 to 2**63 - 1, got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None
    if not 0 <= seed < 2**63:
        msg = f"{seed} is out of range: seeds run from 0 to 2**63 - 1"
        raise argparse.ArgumentTypeError(msg)
    return seed


def _add_topology_options(parser: argparse.ArgumentParser, set_help: str) -> None:
    """``--topology FILE`` and ``--set KEY=VALUE`` (repeatable)."""
    parser.add_argument(
        "--topology",
        metavar="FILE",
        type=Path,
        help="topology TOML file (default: the packaged Mexico City-Cuernavaca highway)",
    )
    parser.add_argument(
        "--set", dest="sets", metavar="KEY=VALUE", action="append", default=[], help=set_help
    )


def _add_out_and_quiet(parser: argparse.ArgumentParser, default_out: str) -> None:
    parser.add_argument(
        "--out", type=_out_dir, default=Path(default_out), help=f"output directory ({default_out})"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")


def _add_study_options(parser: argparse.ArgumentParser, default_out: str) -> None:
    _add_topology_options(
        parser, "override a topology or model entry, e.g. model.R=0.3 or demand.warmup=5000"
    )
    parser.add_argument("--seed", type=_seed, default=1, help="random seed (default: 1)")
    _add_out_and_quiet(parser, default_out)
    _add_force(parser)


def _add_force(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace --out whole if it exists and is not empty (default: refuse)",
    )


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


def _load(
    args: argparse.Namespace, overrides: dict[str, str], *, sumo_twin: bool = False
) -> Topology:
    from mchca import load_topology  # noqa: PLC0415 - keeps --help fast

    return load_topology(args.topology, overrides, sumo_twin=sumo_twin)


def _cmd_topology_check(args: argparse.Namespace) -> None:
    from mchca import load_topology, topology_summary  # noqa: PLC0415

    topology = load_topology(args.file, sumo_twin=True)
    sys.stdout.write(topology_summary(topology, str(args.file)) + "\n")


def _cmd_run(args: argparse.Namespace) -> None:
    # The libraries and the topology loaded first live as long as the run: no collection
    # need look at them, during their loading or after (gc.freeze; unfrozen at the end,
    # for a caller of main() that goes on). The default run's collections took 0.081 s,
    # 0.011 s so.
    gc.disable()
    try:
        from mchca import check_output_dir, run_study_columns  # noqa: PLC0415

        overrides = _parse_sets(args.sets)
        topology = _load(args, overrides)
    finally:
        gc.freeze()
        gc.enable()
    try:
        check_output_dir(args.out, replace=args.force)
        options = {"topology": str(args.topology or "<default>"), "set": overrides}
        record = run_study_columns(
            topology, seed=args.seed, progress=not args.quiet, options=options, encode_grid=True
        )
        out = record.write(args.out, replace=args.force)  # pandas is never loaded
    finally:
        gc.unfreeze()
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
    from mchca import fundamental_diagram, write_fd  # noqa: PLC0415

    if args.lanes != 1:
        msg = "--lanes: only one-lane rings are measured by 'mchca fd' (use --lanes 1)"
        raise OptionError(msg)
    started = time.perf_counter()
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
    options = {k: v for k, v in vars(args).items() if k not in {"func", "out", "quiet", "force"}}
    wall = time.perf_counter() - started
    out = write_fd(table, args.out, options=options, replace=args.force, wall_seconds=wall)
    sys.stdout.write(f"wrote {out}/fd.csv and {out}/fd.png\n")


def _cmd_plot(args: argparse.Namespace) -> None:
    from mchca import plot_run  # noqa: PLC0415

    detectors = [d.strip() for d in args.detectors.split(",") if d.strip()]
    if args.detectors.strip() and not detectors:
        msg = f"--detectors {args.detectors!r}: name detectors separated by commas, e.g. D1,D10"
        raise OptionError(msg)
    written = plot_run(args.dir, detectors=detectors, out_dir=args.out)
    for path in written:
        sys.stdout.write(f"wrote {path}\n")


def _cmd_sumo(args: argparse.Namespace) -> None:
    from sumo_net import run_sumo_twin  # noqa: PLC0415

    overrides = _parse_sets(args.sets)
    topology = _load(args, overrides, sumo_twin=True)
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
        replace=args.force,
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
        replace=args.force,
        match=args.match,
    )
    sys.stdout.write(f"report: {report}\n")


def _cmd_capacity(args: argparse.Namespace) -> None:
    from comparison import measure_capacities, write_capacities  # noqa: PLC0415
    from mchca import check_output_dir  # noqa: PLC0415

    topology = _load(args, {}, sumo_twin=True)
    check_output_dir(args.out, replace=args.force)
    out = write_capacities(measure_capacities(topology), args.out, replace=args.force)
    sys.stdout.write(f"wrote {out}/capacity.csv, fd.csv and fd.png\n")


def _flagged(flag: str, text: str, parse: Callable[[str], _T]) -> _T:
    """Parse an option's text; a fault names the option."""
    try:
        return parse(text)
    except OptionError as err:
        raise OptionError(f"{flag}: {err}") from None


def _ensemble_options(args: argparse.Namespace) -> dict[str, Any]:
    from comparison import check_model, parse_seeds  # noqa: PLC0415

    _flagged("--model", args.model, check_model)
    return {
        "model": args.model,
        "seeds": _flagged("--seeds", args.seeds, parse_seeds),
        "out_dir": args.out,
        "topology_path": args.topology,
        "overrides": _parse_sets(args.sets),
        "variant": args.variant,
        "car_following": args.car_following,
        "scheduler": args.scheduler,
        "workers": args.workers,
        "progress": not args.quiet,
    }


def _report_failures(failed: Sequence[Any], out: Path) -> None:
    for outcome in failed:
        sys.stderr.write(f"mchca: {outcome.task.label} failed: {outcome.error}\n")
    if failed:
        sys.stderr.write(f"mchca: {len(failed)} run(s) failed; the others are in {out}\n")
        raise SystemExit(EXIT_RUNS_FAILED)


def _cmd_ensemble(args: argparse.Namespace) -> None:
    from comparison import run_ensemble  # noqa: PLC0415

    result = run_ensemble(**_ensemble_options(args))
    sys.stdout.write(f"report: {result.report}\n")
    _report_failures(result.failed, result.out_dir)


def _cmd_sweep(args: argparse.Namespace) -> None:
    from comparison import parse_vary, run_sweep  # noqa: PLC0415

    vary = dict(_flagged("--vary", text, parse_vary) for text in args.vary)
    if len(vary) != len(args.vary):
        msg = "--vary: a key is given twice"
        raise OptionError(msg)
    result = run_sweep(vary=vary, **_ensemble_options(args))
    sys.stdout.write(f"report: {result.report}\n")
    _report_failures(result.failed, result.out_dir)


def _add_ensemble_options(parser: argparse.ArgumentParser, default_out: str) -> None:
    parser.add_argument(
        "--model", default="ca", help="ca, sumo or pair (both models per seed; default: ca)"
    )
    parser.add_argument("--seeds", default="1-20", help="seeds, e.g. 1-20 or 1,3,5 (1-20)")
    _add_topology_options(
        parser, "override a topology or model entry for every run, e.g. model.R=0.3"
    )
    parser.add_argument(
        "--variant", default=None, help="no_toll, extra_lane or incident (where they apply)"
    )
    _add_car_following(parser)
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a local cluster)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes of the local cluster (default: one per core)",
    )
    _add_out_and_quiet(parser, default_out)


def _cmd_report(args: argparse.Namespace) -> None:
    from comparison import read_station_map, report_from_sources  # noqa: PLC0415

    stations = None
    if args.pems_stations is not None:
        stations = read_station_map(args.pems_stations, args.effective_vehicle_length)
    elif args.effective_vehicle_length is not None:
        msg = "--effective-vehicle-length applies only with --pems-stations"
        raise OptionError(msg)
    report = report_from_sources(
        args.sources,
        out_dir=args.out,
        topology_path=args.topology,
        stations=stations,
        replace=args.force,
    )
    sys.stdout.write(f"report: {report}\n")


def _add_fd_command(sub: _Commands) -> None:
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
    fd.add_argument("--seed", type=_seed, default=1, help="random seed")
    fd.add_argument("--update", choices=("ordered", "parallel"), default="ordered")
    fd.add_argument("--out", type=_out_dir, default=Path("results/fd"), help="output directory")
    fd.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_force(fd)
    fd.set_defaults(func=_cmd_fd)


def _add_report_command(sub: _Commands) -> None:
    report = sub.add_parser(
        "report",
        help="compare finished runs and observed data, and write the report",
        formatter_class=_formatter,
        epilog=_examples(
            "mchca report results/ca results/sumo --out results/report",
            "mchca report results/ca observed.csv --out results/vs-observed",
            "mchca report d07_text_station_5min_2024_05_01.txt results/ca "
            "--pems-stations stations.csv --topology my.toml --out results/vs-pems",
        ),
    )
    report.add_argument(
        "sources", nargs="+", type=Path, metavar="SOURCE", help="run directories or CSV files"
    )
    report.add_argument("--out", type=_out_dir, default=Path("results/report"))
    _add_force(report)
    report.add_argument(
        "--topology",
        type=Path,
        default=None,
        help="topology whose road, schedule and expectations the sources are judged against "
        "(default: the one the first run carries)",
    )
    report.add_argument(
        "--pems-stations",
        type=Path,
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
    report.set_defaults(func=_cmd_report)


def _add_capacity_command(sub: _Commands) -> None:
    capacity = sub.add_parser(
        "capacity",
        help="measure every bottleneck's capacity and the fundamental diagram in both models",
        formatter_class=_formatter,
        description="Queue discharge at every lane drop, merge, speed limit and toll, on short "
        "cut-outs; writes capacity.csv, fd.csv and fd.png into --out.",
        epilog=_examples("mchca capacity", "mchca capacity --topology study.toml --out cap"),
    )
    capacity.add_argument("--topology", metavar="FILE", type=Path, help="topology TOML file")
    capacity.add_argument("--out", type=_out_dir, default=Path("results/capacity"))
    capacity.add_argument("--quiet", action="store_true", help="no progress messages")
    _add_force(capacity)
    capacity.set_defaults(func=_cmd_capacity)


def _add_ensemble_commands(sub: _Commands) -> None:
    """The ``ensemble`` and ``sweep`` subcommands."""
    ensemble = sub.add_parser(
        "ensemble",
        help="run a study over many seeds on Dask and summarise the spread",
        formatter_class=_formatter,
        description="One run per seed (and model), each a Dask task in its own worker "
        "process; DIR/runs/ holds every run, a rerun skips finished ones. Writes "
        "ensemble.csv, bands.csv, summary.json and report.html into --out. Exit status 1 "
        "if a run failed (the others are kept).",
        epilog=_examples(
            "mchca ensemble --model ca --seeds 1-20 --out results/ens",
            "mchca ensemble --model pair --seeds 1-4 --out results/ens-pair",
            "mchca ensemble --seeds 1-100 --scheduler tcp://10.0.0.5:8786 --out results/big",
        ),
    )
    _add_ensemble_options(ensemble, "results/ensemble")
    ensemble.set_defaults(func=_cmd_ensemble)

    sweep = sub.add_parser(
        "sweep",
        help="an ensemble at every combination of varied topology entries",
        formatter_class=_formatter,
        description="Any entry that --set accepts can vary; every combination runs every "
        "seed. Writes sweep.csv, summary.json and report.html into --out.",
        epilog=_examples(
            "mchca sweep --vary toll.capacity_veh_h=3000,3500,4000,4500 --seeds 1-10 "
            "--out results/toll",
            "mchca sweep --vary vehicles.slow_share=0.1,0.2,0.3 --model pair --seeds 1-4",
        ),
    )
    sweep.add_argument(
        "--vary",
        metavar="KEY=V1,V2,...",
        action="append",
        required=True,
        help="a topology entry and its values, e.g. toll.capacity_veh_h=3000,4000",
    )
    _add_ensemble_options(sweep, "results/sweep")
    sweep.set_defaults(func=_cmd_sweep)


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

    _add_fd_command(sub)

    plot = sub.add_parser(
        "plot",
        help="paper-style figures from a finished run",
        formatter_class=_formatter,
        epilog=_examples("mchca plot results/ca", "mchca plot results/ca --detectors D15,D17"),
    )
    plot.add_argument("dir", type=Path, metavar="DIR", help="a run directory (mchca run/sumo)")
    plot.add_argument(
        "--detectors",
        default="",
        help="detectors for the density figure (default: D1,D10,D15,D17 where the run has "
        "them, else its first four)",
    )
    plot.add_argument("--out", type=_out_dir, default=None, help="where to write (default: DIR)")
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
        help="a ready what-if of the topology: no_toll, extra_lane or incident (where they "
        "apply; docs/report.md, docs/events.md)",
    )
    pair.set_defaults(func=_cmd_pair)

    _add_capacity_command(sub)

    _add_report_command(sub)

    _add_ensemble_commands(sub)
    return parser


def _in_cli_words(err: MchcaError, args: argparse.Namespace) -> str:
    """The library's message, with its argument named as this command's flag.

    An :class:`OptionError` names the argument in the library's words (``warmup``); here it
    becomes ``--warmup``. A topology fault found after loading (``<topology>``) gets the
    file's name.
    """
    if isinstance(err, OptionError) and err.option:
        flag = "--" + err.option.replace("_", "-")
        text = str(err)
        for lead in (f"{err.option} ", f"{err.option}:"):
            if text.startswith(lead):
                return flag + text[len(err.option) :]
        return f"{flag}: {text}"
    if isinstance(err, TopologyError) and err.source == "<topology>":
        source = getattr(args, "topology", None) or "<default>"
        return str(TopologyError(source, err.entry, err.message))
    return str(err)


def _skip_exit_collection() -> None:
    """Spare the interpreter's last garbage collection when this process ends.

    At exit Python collects every object once more before freeing the modules: 0.2 s after
    ``mchca run`` (numba, pandas and pydantic hold millions of objects), for nothing, as
    the process is ending. Objects frozen by ``gc.freeze`` (an exit function)
    are left to the operating system; every file the command wrote is closed by then.
    """
    atexit.unregister(gc.freeze)  # once, however often main() runs in one process
    atexit.register(gc.freeze)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mchca`` command; returns the exit status."""
    _skip_exit_collection()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except OutputExistsError as err:
        sys.stderr.write(
            f"mchca {args.command}: error: {err}; choose another --out, or add --force to "
            "replace it whole\n"
        )
        return EXIT_USAGE
    except MchcaError as err:
        text = " ".join(_in_cli_words(err, args).split())  # one line, whatever was written
        sys.stderr.write(f"mchca {args.command}: error: {text}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        sys.stderr.write("mchca: interrupted; no output was written\n")
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
