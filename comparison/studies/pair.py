"""``mchca pair`` and ``mchca report``: run both models on one topology, then compare.

The CA runs in this process; SUMO runs at the same time in a second process (spawned, so
it shares no state). Both get the same validated topology, schedule, seed and warm-up.

Warm-up: the paper's 10 L steps (23.7 h of simulated time on the 64 km road) would make
SUMO run for far longer than the whole study. When the topology asks for ``"10L"`` and no
``--set demand.warmup=...`` is given, the pair gives both models the same shorter warm-up
of ``SHORT_WARMUP_TRAVERSALS`` crossings of the road by a slow vehicle at its top speed
(rounded up to a whole minute): long enough for the first period's flow to fill the road
and settle (tests/comparison/studies/test_pair.py checks it), short enough for ``make demo``.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from comparison.analysis.align import load_source, load_sources, source_from_record
from comparison.judging.analysis import analyse
from comparison.report.pair import write_report
from comparison.studies.children import ctrl_c_left_to_parent
from mchca import (
    SHORT_WARMUP_TRAVERSALS,
    MchcaError,
    OptionError,
    SumoError,
    Topology,
    apply_overrides,
    apply_variant,
    check_output_dir,
    describe_variant,
    load_topology,
    publish_dir,
    read_topology_dict,
    topology_from_dict,
)

if TYPE_CHECKING:
    from multiprocessing.connection import Connection

    from comparison.analysis.align import Source
    from comparison.observed.pems import StationMap
    from comparison.observed.source import ObservedOptions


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
    topology = topology_from_dict(data, where, sumo_twin=True)
    note: dict[str, Any] = {"variant": variant, "warmup_steps": topology.warmup_steps}
    shorter = topology.short_warmup_steps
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
                f"pair warm-up {shorter} s ({SHORT_WARMUP_TRAVERSALS} slow-vehicle crossings of "
                "the road) instead of the paper's 10 L"
            ),
        )
    return topology, note


def _sumo_worker(connection: Connection, job: dict[str, Any]) -> None:
    """Body of the second process: run SUMO and report back through ``connection``.

    Messages: ("progress", done_s, total_s) as it goes, then ("ok", path), ("error", text)
    or ("crash", traceback).
    """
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
            on_progress=lambda done, total: connection.send(("progress", done, total)),
        )
        connection.send(("ok", str(path)))
    except MchcaError as err:
        connection.send(("error", str(err)))
    except Exception as err:  # noqa: BLE001 - any failure must reach the parent as text
        connection.send(("crash", "".join(traceback.format_exception(err))))
    finally:
        connection.close()


class _SumoProcess:
    """SUMO in a spawned process (it shares no state with this one); killed on failure.

    A thread here reads its messages, so its progress bar moves while the CA runs.
    """

    def __init__(self, job: dict[str, Any], *, progress: bool) -> None:
        context = multiprocessing.get_context("spawn")
        self._receiver, sender = context.Pipe(duplex=False)
        self._process = context.Process(target=_sumo_worker, args=(sender, job), daemon=True)
        self._outcome: tuple[str, str] = ("crash", "no result")
        self._bar = tqdm(
            total=None,
            unit="s",
            unit_scale=True,
            desc="SUMO (simulated time)",
            disable=not progress,
            position=1,
            leave=False,
            dynamic_ncols=True,
        )
        with ctrl_c_left_to_parent():  # the group's Ctrl-C: this process ends SUMO's
            self._process.start()
        sender.close()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                message = self._receiver.recv()
            except (EOFError, OSError):
                code = self._process.exitcode
                self._outcome = ("lost", f"its process ended without a result (exit code {code})")
                return
            if message[0] == "progress":
                _, done, total = message
                self._bar.total = total
                self._bar.update(done - self._bar.n)
                continue
            self._outcome = (message[0], message[1])
            return

    def result(self) -> Path:
        """Wait for SUMO; its errors become one-line SumoErrors."""
        self._reader.join()
        self._process.join()
        self._bar.close()
        status, text = self._outcome
        if status == "ok":
            return Path(text)
        if status in {"error", "lost"}:
            raise SumoError(f"SUMO: {text}")
        msg = f"SUMO failed in its process:\n{text}"
        raise RuntimeError(msg)

    def stop(self) -> None:
        """Kill SUMO (when the CA failed or the user interrupted)."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._bar.close()


def run_pair(
    *,
    topology_path: Path | None,
    overrides: dict[str, str],
    out_dir: Path,
    seed: int,
    car_following: str,
    variant: str | None,
    progress: bool,
    replace: bool = False,
    match: str = "capacity",
) -> Path:
    """Run the CA and SUMO on one topology (SUMO in its own process) and compare them.

    ``match``: ``capacity`` calibrates SUMO's discharge to the CA's first (cached), ``none``
    runs the literal twin; both measure the capacities for the report.

    Writes ``out_dir/{ca,sumo}/`` (run records), ``comparison.csv``, ``summary.json``,
    ``report.html`` and ``report.md``; returns the path of ``report.html``. An existing
    non-empty ``out_dir`` is refused unless ``replace``.
    """
    from mchca import run_study  # noqa: PLC0415 - heavy import

    topology, note = pair_topology(topology_path, overrides, variant)
    check_output_dir(out_dir, replace=replace)
    options: dict[str, Any] = {
        "topology": str(topology_path or "<default>"),
        "set": dict(overrides),
        "variant": variant,
        "pair_warmup_steps": note["warmup_steps"],
    }
    sumo_options = {**options, "car_following": car_following, "match": match}
    started = time.perf_counter()
    with publish_dir(out_dir, replace=replace) as staging:
        sumo = _SumoProcess(
            {
                "topology": topology.model_dump(mode="json"),
                "out_dir": str(staging / "sumo"),
                "seed": seed,
                "car_following": car_following,
                "options": sumo_options,
                "match": match,
            },
            progress=progress,
        )
        try:
            ca_started = time.perf_counter()
            ca = run_study(topology, seed=seed, progress=progress, options=options)
            ca.write(staging / "ca")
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
            source_from_record(ca, out_dir / "ca"),
            dataclasses.replace(load_source(staging / "sumo"), path=out_dir / "sumo"),
        ]
        expectations = load_topology(topology_path, overrides).expectations  # the file's own
        analysis = analyse(sources, topology=topology, expectations=expectations)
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


def _road(topology: Topology) -> tuple[float, tuple[tuple[str, float], ...]]:
    """What judging a run against a topology needs to agree: length, detectors (m)."""
    return topology.road.length_m, tuple((d.id, d.position_m) for d in topology.detectors)


def _check_own_road(source: Source, topology: Topology, topology_path: Path | None) -> None:
    """Refuse to judge a run against a topology whose road is not the run's own.

    Overrides of demand or model keep the road (a run with other settings is judged
    fairly); another length or other detectors would judge it against another road.
    """
    own = source.topology
    if own is None or _road(own) == _road(topology):
        return
    (length, detectors), (other_length, other_detectors) = _road(own), _road(topology)
    alike = length == other_length and len(detectors) == len(other_detectors)
    msg = (
        f"{source.path}: the run's road ({length:g} m, {len(detectors)} detectors) is not "
        f"that of {topology_path} ({other_length:g} m, {len(other_detectors)} detectors"
        f"{' at other places or named otherwise' if alike else ''}); judge a run against "
        "its own topology"
    )
    raise OptionError(msg, option="topology")


def report_from_sources(
    sources: list[Path],
    *,
    out_dir: Path,
    topology_path: Path | None,
    stations: StationMap | None = None,
    replace: bool = False,
    observed: ObservedOptions | None = None,
) -> Path:
    """Compare finished runs and observed data (the first is the reference).

    ``stations`` maps PeMS station files to detectors (comparison/observed/pems.py);
    ``observed`` sets the clock and interval of observed data (comparison/observed/source.py).
    Writes the
    report into ``out_dir`` (refused if it exists and is not empty, unless ``replace``);
    returns the path of ``report.html``.
    """
    loaded = load_sources([Path(p) for p in sources], stations, observed)
    topology = load_topology(topology_path) if topology_path is not None else None
    if topology is not None:
        for source in loaded:
            _check_own_road(source, topology, topology_path)
    analysis = analyse(loaded, topology=topology)
    names = ", ".join(s.name for s in analysis.sources)
    intro = [
        f"Sources: {names}; each compared against the first ({analysis.sources[0].name}).",
        *(f"{s.name}: {s.path}" for s in analysis.sources),
    ]
    with publish_dir(out_dir, replace=replace) as staging:
        write_report(analysis, staging, title=f"Comparison: {names}", intro=intro)
    return out_dir / "report.html"
