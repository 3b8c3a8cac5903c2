"""The paper's what-ifs as ready variants of a topology.

They apply to the raw mapping before validation, so the result is checked like any
topology file. A variant is offered only where it applies (``no_toll`` needs a toll).

- ``no_toll``: the toll booth is removed; the plaza section stays, so the road's geometry
  is unchanged and only the booth's capacity limit goes.
- ``extra_lane``: every section gets one more lane, except the toll plaza (the last
  section when there is a toll), which keeps its booths and their capacity: the paper's
  question is whether a wider road helps while the toll stays as it is.

The varied road carries no expectations of its own: those of the file as given (some of
them about this very variant) are what the report judges its runs against.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

from mchca.errors import MchcaError, OptionError
from mchca.topology.expectations import VARIANT_EVENTS, VARIANT_NEEDS, variant_fault
from mchca.topology.load import VariedData, topology_from_dict

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping

    from mchca.topology.schema import Topology


def _no_toll(data: dict[str, Any]) -> dict[str, Any]:
    data.pop("toll", None)
    return data


def _extra_lane(data: dict[str, Any]) -> dict[str, Any]:
    sections = data.get("sections", [])
    keep_last = "toll" in data and len(sections) > 1
    widened = sections[:-1] if keep_last else sections
    for section in widened:
        section["lanes"] = int(section["lanes"]) + 1
    return data


INCIDENT_FROM_M = 45500.0
"""Where the incident's closure starts (m from the entrance)."""

INCIDENT: dict[str, Any] = {
    "kind": "lane_closure",
    "name": next(iter(VARIANT_EVENTS["incident"])),
    "lanes": [1, 2],
    "from_m": INCIDENT_FROM_M,
    "to_m": INCIDENT_FROM_M + 300.0,
    "start_min": 100.0,
    "end_min": 130.0,
}
"""The ``incident`` variant's closure, on the default road (docs/mch.md).

A crash closes the two left lanes (1 and 2) of the three-lane stretch at 45.5-45.8 km,
1.5 km before D13, for 30 min (100-130 min, in the 3500 veh/h period). One closed lane
is not enough there: the flow is capped upstream by the two-lane Tres Marias stretch, and
two lanes carry it.
"""

INCIDENT_DETECTORS = tuple(
    {"id": f"I{k}", "position_m": INCIDENT_FROM_M - 500.0 * k} for k in range(1, 8)
)
"""Detectors every 500 m upstream of the incident (45.0 to 42.0 km), for its queue."""


def _incident(data: dict[str, Any]) -> dict[str, Any]:
    data.setdefault("events", []).append(dict(INCIDENT))
    data.setdefault("detectors", []).extend(dict(d) for d in INCIDENT_DETECTORS)
    return data


VARIANTS: dict[str, tuple[Callable[[dict[str, Any]], dict[str, Any]], str]] = {
    "no_toll": (_no_toll, "the toll booth removed (the plaza section stays)"),
    "extra_lane": (
        _extra_lane,
        "one more lane on every section; the toll plaza and its booths unchanged",
    ),
    "incident": (
        _incident,
        (
            "lanes 1 and 2 of 3 closed at 45.5-45.8 km (1.5 km before D13) from 100 to 130 min; "
            "detectors I1-I7 every 500 m upstream"
        ),
    ),
}
"""Variant name -> (function on the raw topology mapping, one-line description).

Its names are those of ``mchca.topology.expectations.VARIANT_NEEDS`` (a test checks it)."""


def applicable_variants(topology: Topology) -> tuple[str, ...]:
    """The variants that apply to ``topology``.

    No ``no_toll`` on a road without a toll, and none whose changed road would not be valid
    (``incident`` needs the default road's stretch at 45.5 km).
    """
    has_toll = topology.toll is not None
    data = topology.model_dump(mode="json", exclude={"expectations"})
    found = []
    for variant in VARIANT_NEEDS:
        if variant_fault(variant, has_toll=has_toll):
            continue
        try:
            topology_from_dict(apply_variant(data, variant), f"<variant {variant}>")
        except MchcaError:
            continue
        found.append(variant)
    return tuple(found)


def apply_variant(data: Mapping[str, Any], variant: str | None) -> dict[str, Any]:
    """Return a copy of the raw topology mapping with ``variant`` applied (None: as is).

    With a variant, the copy is a :class:`~mchca.topology.load.VariedData`: a fault of an
    entry the variant added is reported as the variant's.
    """
    result = copy.deepcopy(dict(data))
    if variant is None:
        return result
    if variant not in VARIANTS:
        msg = f"variant {variant!r}: unknown; known ones: {', '.join(VARIANTS)}"
        raise OptionError(msg)
    fault = variant_fault(variant, has_toll="toll" in result)
    if fault:
        msg = f"topology: {fault}"
        raise OptionError(msg)
    result.pop("expectations", None)
    before = {name: len(result.get(name, ())) for name in ("events", "detectors")}
    return VariedData(VARIANTS[variant][0](result), variant, before)


def describe_variant(variant: str | None) -> str:
    """One line for reports."""
    if variant is None:
        return "none: the topology as given"
    return f"{variant}: {VARIANTS[variant][1]}"
