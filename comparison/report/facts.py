"""The report's congested regions and stylized facts, compared across sources.

"Congested regions" lists each source's regions and pairs them with the reference's (the
first source) by head position; "Stylized facts" sets each source's congested-wave speed
and capacity drop beside the empirical references. Times are clock times (HH:MM) where a
source's clock is known, else minutes.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from comparison.observed.clock import clock_time
from comparison.report.document import Section, Table, km

if TYPE_CHECKING:
    from comparison.analysis.align import Source
    from comparison.analysis.regions import CongestedRegion
    from comparison.judging.analysis import Analysis


WAVE_REFERENCE = (
    "about 15 km/h upstream (Treiber & Kesting, Traffic Flow Dynamics, 2013; "
    "Schönhof & Helbing 2007)"
)
"""The empirical speed of congested waves on motorways, and where it comes from."""
DROP_REFERENCE = (
    "a few to about 30 % below the capacity (Hall & Agyemang-Duah 1991; Cassidy & Bertini "
    "1999; Srivastava & Geroliminis 2013)"
)
"""The empirical capacity drop, and where it comes from."""


def _time_unit(source: Source) -> str:
    return "clock" if source.clock_t0_min is not None else "min"


def _hours(value: float) -> str:
    return f"{value:.0f}" if math.isfinite(value) else "-"


def _speed(value: float) -> str:
    return f"{value:.1f}" if math.isfinite(value) else "-"


def _regions_table(analysis: Analysis, source: Source) -> Table:
    facts = analysis.facts[source.name]
    unit = _time_unit(source)
    header = (
        "region",
        "head (km)",
        "tail reaches (km)",
        f"start ({unit})",
        f"end ({unit})",
        "duration (min)",
        "largest extent (km)",
        "tail speed upstream (km/h)",
        "wave speed (km/h, pairs)",
        "delay (veh·h)",
    )
    t0 = source.clock_t0_min
    waves = facts.waves

    def wave(index: int) -> str:
        own = waves.for_region(index) if waves is not None else None
        if own is None or own.n_pairs == 0:
            return "-"
        return f"{_speed(own.median_km_h)} ({own.n_pairs})"

    rows = tuple(
        (
            str(number),
            km(r.head_m),
            km(r.tail_min_m),
            clock_time(r.start_min, t0),
            clock_time(r.end_min, t0),
            f"{r.duration_min:g}",
            km(r.extent_max_m),
            _speed(r.tail_speed_km_h),
            wave(number - 1),
            _hours(r.delay_veh_h),
        )
        for number, r in enumerate(facts.regions, start=1)
    )
    note = (
        f"From {facts.regions_from}; delay with {facts.lanes_from}."
        if facts.regions
        else f"No congested region ({facts.regions_from})."
    )
    return Table(f"Regions of {source.name}", header, rows, note)


def _difference(a: float, b: float, scale: float = 1.0, digits: int = 1) -> str:
    value = (b - a) / scale
    return f"{value:+.{digits}f}" if math.isfinite(value) else "-"


def _matched_table(analysis: Analysis) -> Table | None:
    if not analysis.region_pairs:
        return None
    reference = analysis.sources[0]
    header = (
        "source",
        f"head (km): {reference.name}",
        "head (km): source",
        "head difference (km)",
        f"onset: {reference.name}",
        "onset: source",
        "onset difference (min)",
        f"duration (min): {reference.name}",
        "duration difference (min)",
        f"largest extent (km): {reference.name}",
        "extent difference (km)",
        f"delay (veh·h): {reference.name}",
        "delay difference (veh·h)",
    )
    rows = []
    by_name = {s.name: s for s in analysis.sources}
    for name, pairs in analysis.region_pairs.items():
        other = by_name[name]
        for ref, region in pairs:
            rows.append(
                (
                    name,
                    km(ref.head_m),
                    km(region.head_m),
                    _difference(ref.head_m, region.head_m, 1e3, 2),
                    clock_time(ref.start_min, reference.clock_t0_min),
                    clock_time(region.start_min, other.clock_t0_min),
                    _difference(ref.start_min, region.start_min, digits=0),
                    f"{ref.duration_min:g}",
                    _difference(ref.duration_min, region.duration_min, digits=0),
                    km(ref.extent_max_m),
                    _difference(ref.extent_max_m, region.extent_max_m, 1e3, 2),
                    _hours(ref.delay_veh_h),
                    _difference(ref.delay_veh_h, region.delay_veh_h, digits=0),
                )
            )
    note = (
        f"Regions pair when their heads lie within {km(analysis.region_criteria.match_tolerance_m)}"
        " km and their spans overlap in time, closest heads first; differences are source "
        f"minus {reference.name}. Onsets compare in each source's own time."
    )
    return Table("Regions matched across sources", header, tuple(rows), note)


def _unmatched_lines(analysis: Analysis) -> tuple[str, ...]:
    """One line per source naming the regions no other source shares with the reference."""
    reference = analysis.sources[0]
    lines = []
    for name, pairs in analysis.region_pairs.items():
        theirs = [r for r in analysis.facts[name].regions if all(r is not b for _, b in pairs)]
        ours = [
            r for r in analysis.facts[reference.name].regions if all(r is not a for a, _ in pairs)
        ]
        parts = []
        if ours:
            parts.append(f"{len(ours)} of {reference.name} ({_heads(ours)}) not in {name}")
        if theirs:
            parts.append(f"{len(theirs)} of {name} ({_heads(theirs)}) not in {reference.name}")
        if parts:
            lines.append("Unmatched regions: " + "; ".join(parts) + ".")
    return tuple(lines)


def _heads(regions: list[CongestedRegion]) -> str:
    return ", ".join(f"head at km {km(r.head_m)}" for r in regions)


def regions_section(analysis: Analysis) -> Section | None:
    """Each source's congested regions, then those matched across sources."""
    if all(s.spacetime is None for s in analysis.sources):
        return None
    definition = (
        "A congested region: a connected area of the space-time grid with "
        f"{analysis.region_criteria.describe()}. The detector jams above follow the paper; "
        "the regions are what the sources are compared on here."
    )
    lines = (definition, *_unmatched_lines(analysis))
    tables = [_regions_table(analysis, s) for s in analysis.sources]
    matched = _matched_table(analysis)
    if matched is not None:
        tables.append(matched)
    return Section("Congested regions", lines=lines, tables=tuple(tables))


def _waves_table(analysis: Analysis) -> Table:
    header = ("source", "wave speed upstream (km/h)", "station pairs", "measured on")
    rows = []
    for source in analysis.sources:
        facts = analysis.facts[source.name]
        waves = facts.waves
        if waves is None or waves.n_pairs == 0:
            rows.append((source.name, "-", "0", facts.waves_from))
            continue
        speed = _speed(waves.median_km_h)
        if math.isfinite(waves.stderr_km_h):
            speed += f" ± {waves.stderr_km_h:.1f}"
        rows.append((source.name, speed, str(waves.n_pairs), facts.waves_from))
    note = (
        "The median over neighbouring station pairs inside a region of the lag that best "
        "correlates their 1-min speeds, ± its standard error. Empirical: "
        f"{WAVE_REFERENCE}."
    )
    return Table("Congested-wave speed", header, tuple(rows), note)


def _drops_table(analysis: Analysis) -> Table:
    header = (
        "source",
        "region",
        "station (km)",
        "capacity before (veh/h)",
        "discharge (veh/h)",
        "capacity drop (veh/h)",
        "capacity drop (%)",
    )
    rows = tuple(
        (
            source.name,
            str(d.region + 1),
            f"{d.station} ({km(d.position_m)})",
            _hours(d.capacity_veh_h),
            _hours(d.discharge_veh_h),
            _hours(d.drop_veh_h),
            _speed(d.drop_pct),
        )
        for source in analysis.sources
        for d in analysis.facts[source.name].discharges
    )
    note = (
        "At the first station downstream of each region's head, all lanes: the capacity is "
        "the highest 15-min mean flow in the hour before the onset, the discharge the mean "
        f"flow while the region stands. Empirical: {DROP_REFERENCE}."
    )
    return Table("Discharge and capacity drop", header, rows, note)


def stylized_facts_section(analysis: Analysis) -> Section | None:
    """Wave speeds and capacity drops of every source, beside the empirical references."""
    if not any(f.regions for f in analysis.facts.values()):
        return None
    return Section("Stylized facts", tables=(_waves_table(analysis), _drops_table(analysis)))


def left_out_lines(analysis: Analysis) -> tuple[str, ...]:
    """One line per station a source left out, with the reason."""
    return tuple(
        f"{source.name}: station {station} left out: {reason}"
        for source in analysis.sources
        for station, reason in source.left_out.items()
    )
