"""``mchca pair`` and ``mchca report``: run both models on one topology, then compare.

The CA runs in this process; SUMO runs at the same time in a second process (spawned, so
it shares no state). Both get the same validated topology, schedule, seed and warm-up.

Warm-up: the paper's 10 L steps (23.7 h of simulated time on the 64 km road) would make
SUMO run for far longer than the whole study. When the topology asks for ``"10L"`` and no
``--set demand.warmup=...`` is given, the pair gives both models the same shorter warm-up
of ``PAIR_WARMUP_TRAVERSALS`` crossings of the road by a slow vehicle at its top speed
(rounded up to a whole minute): long enough for the first period's flow to fill the road
and settle (tests/test_comparison_pair.py checks it), short enough for ``make demo``.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import sys
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Any

from comparison._align import load_source
from comparison._analysis import analyse
from comparison._report import write_report
from comparison._variants import apply_variant, describe_variant
from mchca._errors import MchcaError, OptionError
from mchca._output import staged_output_dir
from mchca._topology import (
    Topology,
    apply_overrides,
    load_topology,
    read_topology_dict,
    topology_from_dict,
)
from mchca._units import km_h_to_m_s, s_to_steps

if TYPE_CHECKING:
    from multiprocessing.connection import Connection

PAIR_WARMUP_TRAVERSALS = 2
"""The pair's warm-up: this many road crossings by a slow vehicle at its top speed."""


def pair_warmup_steps(topology: Topology) -> int:
    """Return the pair's shorter warm-up for ``topology`` (steps, whole minutes)."""
    slow_m_s = km_h_to_m_s(topology.vehicles.slow.vmax_km_h)
    seconds = PAIR_WARMUP_TRAVERSALS * topology.road.length_m / slow_m_s
    return s_to_steps(60.0 * math.ceil(seconds / 60.0))


def pair_topology(
    topology_path: Path | None, overrides: dict[str, str], variant: str | None
) -> tuple[Topology, dict[str, Any]]:
    """Build the topology both models run: file, overrides, variant, pair warm-up.

    Returns it and a note of what the pair changed (for run.json and the report).
    """
    data, source = read_topology_dict(topology_path)
    data = apply_overrides(data, overrides, source)
    data = apply_variant(data, variant)
    where = f"{source} (variant {variant})" if variant else source
    topology = topology_from_dict(data, where)
    note: dict[str, Any] = {"variant": variant, "warmup_steps": topology.warmup_steps}
    shorter = pair_warmup_steps(topology)
    if (
        topology.demand.warmup == "10L"
        and "demand.warmup" not in overrides
        and shorter < topology.warmup_steps
    ):
        data.setdefault("demand", {})["warmup"] = shorter
        topology = topology_from_dict(data, where)
        note.update(
            warmup_steps=shorter,
            warmup_note=(
                f"pair warm-up {shorter} s ({PAIR_WARMUP_TRAVERSALS} slow-vehicle crossings of "
                "the road) instead of the paper's 10 L"
            ),
        )
    return topology, note


def _sumo_worker(connection: Connection, job: dict[str, Any]) -> None:
    """Body of the second process: run SUMO and send back ("ok", path) or ("error", text)."""
    try:
        from sumo_net import run_sumo_twin  # noqa: PLC0415 - only the worker needs SUMO

        topology = topology_from_dict(job["topology"], "<pair topology>")
        path = run_sumo_twin(
            topology,
            Path(job["out_dir"]),
            match=job["match"],
            seed=job["seed"],
            car_following=job["car_following"],
            progress=False,
            options=job["options"],
        )
        connection.send(("ok", str(path)))
    except MchcaError as err:
        connection.send(("error", str(err)))
    except Exception as err:  # noqa: BLE001 - any failure must reach the parent as text
        connection.send(("crash", "".join(traceback.format_exception(err))))
    finally:
        connection.close()


class _SumoProcess:
    """SUMO in a spawned process (it shares no state with this one); killed on failure."""

    def __init__(self, job: dict[str, Any]) -> None:
        context = multiprocessing.get_context("spawn")
        self._receiver, sender = context.Pipe(duplex=False)
        self._process = context.Process(target=_sumo_worker, args=(sender, job), daemon=True)
        self._process.start()
        sender.close()

    def result(self) -> Path:
        """Wait for SUMO; its errors become one-line OptionErrors."""
        try:
            status, text = self._receiver.recv()
        except EOFError:
            self._process.join()
            msg = f"SUMO: its process ended without a result (exit code {self._process.exitcode})"
            raise OptionError(msg) from None
        self._process.join()
        if status == "ok":
            return Path(text)
        if status == "error":
            raise OptionError(f"SUMO: {text}")
        msg = f"SUMO failed in its process:\n{text}"
        raise RuntimeError(msg)

    def stop(self) -> None:
        """Kill SUMO (when the CA failed or the user interrupted)."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()


def _run_ca(
    topology: Topology, out_dir: Path, seed: int, progress: bool, options: dict[str, Any]
) -> Path:
    from mchca._study import run_study, write_study  # noqa: PLC0415 - heavy import

    result = run_study(topology, seed=seed, progress=progress, options=options)
    return Path(write_study(result, out_dir))


def run_pair(
    *,
    topology_path: Path | None,
    overrides: dict[str, str],
    out_dir: Path,
    seed: int,
    car_following: str,
    variant: str | None,
    progress: bool,
    match: str = "capacity",
) -> Path:
    """Run the CA and SUMO on one topology (SUMO in its own process) and compare them.

    ``match``: ``capacity`` calibrates SUMO's discharge to the CA's first (cached), ``none``
    runs the literal twin; both measure the capacities for the report.

    Writes ``out_dir/{ca,sumo}/``, ``comparison.csv``, ``summary.json``, ``report.html``
    and ``report.md``; returns the path of ``report.html``.
    """
    topology, note = pair_topology(topology_path, overrides, variant)
    options: dict[str, Any] = {
        "topology": str(topology_path or "<default>"),
        "set": dict(overrides),
        "variant": variant,
        "pair_warmup_steps": note["warmup_steps"],
    }
    sumo_options = {**options, "car_following": car_following, "match": match}
    started = time.perf_counter()
    with staged_output_dir(out_dir) as staging:
        sumo = _SumoProcess(
            {
                "topology": topology.model_dump(mode="json"),
                "out_dir": str(staging / "sumo"),
                "seed": seed,
                "car_following": car_following,
                "options": sumo_options,
                "match": match,
            }
        )
        try:
            if progress:
                sys.stderr.write("mchca pair: SUMO runs in a second process; CA here\n")
            ca_started = time.perf_counter()
            _run_ca(topology, staging / "ca", seed, progress, options)
            ca_wall = time.perf_counter() - ca_started
            sumo.result()
        finally:
            sumo.stop()
        sumo_wall = time.perf_counter() - started
        if progress:
            sys.stderr.write(
                f"mchca pair: CA {ca_wall:.0f} s, both done after {sumo_wall:.0f} s; comparing\n"
            )
        sources = [
            dataclasses.replace(load_source(staging / name), path=out_dir / name)
            for name in ("ca", "sumo")
        ]
        analysis = analyse(sources, topology=topology)
        warmup = note.get("warmup_note", f"{note['warmup_steps']} s as the topology says")
        intro = [
            (
                f"The cellular automaton (ca) and SUMO ({car_following}) on "
                f"{topology.road.name}; seed {seed}."
            ),
            f"Variant: {describe_variant(variant)}.",
            f"Warm-up: {warmup}.",
            "Sources are compared against the first one (ca).",
        ]
        extra = {
            "pair": {
                **note,
                "seed": seed,
                "car_following": car_following,
                "match": match,
                "overrides": dict(overrides),
                "wall_seconds_ca": ca_wall,
                "wall_seconds_total": time.perf_counter() - started,
            }
        }
        title = "Paired study: CA and SUMO" + (f", variant {variant}" if variant else "")
        write_report(analysis, staging, title=title, intro=intro, extra_summary=extra)
    return out_dir / "report.html"


def report_from_sources(sources: list[Path], *, out_dir: Path, topology_path: Path | None) -> Path:
    """Compare finished runs and observed CSVs (the first is the reference).

    Writes the report into ``out_dir``; returns the path of ``report.html``.
    """
    loaded = [load_source(Path(p)) for p in sources]
    topology = load_topology(topology_path) if topology_path is not None else None
    analysis = analyse(loaded, topology=topology)
    names = ", ".join(s.name for s in analysis.sources)
    intro = [
        f"Sources: {names}; each compared against the first ({analysis.sources[0].name}).",
        *(f"{s.name}: {s.path}" for s in analysis.sources),
    ]
    with staged_output_dir(out_dir) as staging:
        write_report(analysis, staging, title=f"Comparison: {names}", intro=intro)
    return out_dir / "report.html"
