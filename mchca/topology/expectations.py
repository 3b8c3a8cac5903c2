"""What a study should show, written in its topology file (``[[expectations]]``).

Each entry has a ``kind``, the fields of that kind, a ``source`` (where the expectation
comes from: a paper's section, a field survey) and optionally a ``text`` (the statement as
the report shows it; by default one is built from the fields). The comparison report
judges every source against these entries only; a road without them gets no verdicts.

Kinds (times in minutes from the start of the first demand period):

- ``never_jams``: none of ``detectors`` jams;
- ``onset_window``: ``detector``'s jam onset falls in [``from_min``, ``to_min``], and, if
  ``after`` names a detector, later than that detector's onset;
- ``jam_reaches``: the jam reaches ``to_detector`` ``after_min`` +- ``tolerance_min``
  after ``from_detector`` (onset difference);
- ``rise_reaches``: the demand rise reaches ``to_detector`` ``after_min`` +-
  ``tolerance_min`` after ``from_detector`` (delay of the inflow schedule);
- ``variant_free``: under the what-if ``variant``, no detector jams;
- ``variant_jam_remains``: under the what-if ``variant``, a queue still arrives somewhere;
- ``event_queue_forms``: a queue forms upstream of the named ``event`` within
  ``within_min`` of its start;
- ``event_queue_clears``: that queue clears within ``within_min`` of the event's end;
- ``event_tail_reaches``: that queue's tail reaches ``position_m`` (a detector at or
  upstream of it jams).

The three event kinds name a lane closure or speed limit of ``[[events]]`` by its
``name``; with ``variant`` they are about an event the what-if adds (``incident``).

A variant's entries are judged only on runs of that variant; every other entry only on
runs of the topology as given. Faults are reported as ``expectations[i].field: ...`` by
the topology loader (one line, naming the file).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BeforeValidator, Field, PlainSerializer, PlainValidator, SerializationInfo

from mchca.topology.fields import POSITION_TOLERANCE_M, Frozen, Id, Minutes, Position, Text

if TYPE_CHECKING:
    from collections.abc import Mapping

TOLERANCE_MIN = 5.0
"""Default tolerance of the time kinds (min): one 5-min detector interval."""

VARIANT_NEEDS = {"no_toll": "a toll booth", "extra_lane": "", "incident": ""}
"""The what-ifs a study may name, and what a road needs for each to apply ('' = nothing)."""

VARIANT_EVENTS: dict[str, dict[str, str]] = {"incident": {"incident": "lane_closure"}}
"""The named events each what-if adds, by name, with their kind (a test checks them)."""

Said = Annotated[Text, Field(min_length=1)]
"""Free text that must not be empty."""


def _as_tuple(value: object) -> object:
    """Let ``detectors`` be one id or a list of ids."""
    return (value,) if isinstance(value, str) else value


class _Entry(Frozen):
    source: Said
    """Where the expectation comes from (free text, shown in the report)."""
    text: Text = ""
    """The statement as shown; empty: built from the fields."""

    @property
    def under_variant(self) -> str | None:
        """The what-if the entry is about (None: the topology as given)."""
        return None

    def detectors_named(self) -> tuple[str, ...]:
        """Every detector id the entry names."""
        return ()

    def statement(self) -> str:
        """The statement shown in the report."""
        return self.text or self.default_text()

    def default_text(self) -> str:
        """A statement built from the fields."""
        raise NotImplementedError

    def expected(self) -> str:
        """The expected figure, in a few words."""
        raise NotImplementedError


class NeverJams(_Entry):
    """None of ``detectors`` jams."""

    kind: Literal["never_jams"]
    detectors: Annotated[tuple[Id, ...], Field(min_length=1), BeforeValidator(_as_tuple)]

    def detectors_named(self) -> tuple[str, ...]:
        """The detectors that must stay free."""
        return self.detectors

    def default_text(self) -> str:
        """E.g. ``D1, D2 never jam``."""
        verb = "never jams" if len(self.detectors) == 1 else "never jam"
        return f"{', '.join(self.detectors)} {verb}"

    def expected(self) -> str:
        """``no jam``."""
        return "no jam"


class OnsetWindow(_Entry):
    """``detector``'s onset lies in [from_min, to_min] (and after ``after``'s onset)."""

    kind: Literal["onset_window"]
    detector: Id
    from_min: Minutes
    to_min: Minutes
    after: Id | None = None

    def detectors_named(self) -> tuple[str, ...]:
        """The detector, and the one it must follow."""
        return (self.detector,) if self.after is None else (self.detector, self.after)

    def default_text(self) -> str:
        """E.g. ``D17 jams between minute 130 and 140``."""
        later = f", after {self.after}" if self.after else ""
        return f"{self.detector} jams between minute {self.from_min:g} and {self.to_min:g}{later}"

    def expected(self) -> str:
        """E.g. ``onset 130-140 min``."""
        later = f", after {self.after}" if self.after else ""
        return f"onset {self.from_min:g}-{self.to_min:g} min{later}"


class _Reaches(_Entry):
    from_detector: Id
    to_detector: Id
    after_min: Minutes
    tolerance_min: Minutes = TOLERANCE_MIN

    def detectors_named(self) -> tuple[str, ...]:
        """Both detectors."""
        return (self.from_detector, self.to_detector)

    def expected(self) -> str:
        """E.g. ``15 ± 5 min``."""
        return f"{self.after_min:g} ± {self.tolerance_min:g} min"


class JamReaches(_Reaches):
    """The jam reaches ``to_detector`` ``after_min`` (+- tolerance) after ``from_detector``."""

    kind: Literal["jam_reaches"]

    def default_text(self) -> str:
        """E.g. ``The jam reaches D15 about 15 min after D17``."""
        return (
            f"The jam reaches {self.to_detector} about {self.after_min:g} min after "
            f"{self.from_detector}"
        )


class RiseReaches(_Reaches):
    """The demand rise reaches ``to_detector`` ``after_min`` (+- tolerance) after ``from``."""

    kind: Literal["rise_reaches"]

    def default_text(self) -> str:
        """E.g. ``D10 sees the inflow rise about 15 min after D1``."""
        return (
            f"{self.to_detector} sees the inflow rise about {self.after_min:g} min after "
            f"{self.from_detector}"
        )


class _UnderVariant(_Entry):
    variant: Said

    @property
    def under_variant(self) -> str | None:
        """The what-if the entry is about."""
        return self.variant


class VariantFree(_UnderVariant):
    """Under ``variant``, no detector jams."""

    kind: Literal["variant_free"]

    def default_text(self) -> str:
        """E.g. ``Under no_toll the road stays in free flow``."""
        return f"Under {self.variant} the road stays in free flow"

    def expected(self) -> str:
        """``no jam``."""
        return "no jam"


class VariantJamRemains(_UnderVariant):
    """Under ``variant``, a queue still arrives at some detector."""

    kind: Literal["variant_jam_remains"]

    def default_text(self) -> str:
        """E.g. ``Under extra_lane the jam remains``."""
        return f"Under {self.variant} the jam remains"

    def expected(self) -> str:
        """``the jam remains``."""
        return "the jam remains"


class _AboutEvent(_Entry):
    """An expectation about the queue of one event (a lane closure or a speed limit)."""

    event: Id
    """The event's ``name`` in ``[[events]]`` (or in the road the ``variant`` makes)."""
    variant: Said | None = None
    """The what-if that adds the event (None: the event is in the topology as given)."""

    @property
    def under_variant(self) -> str | None:
        """The what-if the entry is about (None: the topology as given)."""
        return self.variant


class EventQueueForms(_AboutEvent):
    """A queue forms upstream of ``event`` within ``within_min`` of its start."""

    kind: Literal["event_queue_forms"]
    within_min: Minutes

    def default_text(self) -> str:
        """E.g. ``A queue forms behind incident within 15 min``."""
        return f"A queue forms behind {self.event} within {self.within_min:g} min"

    def expected(self) -> str:
        """E.g. ``first jam <= 15 min after the start``."""
        return f"first jam <= {self.within_min:g} min after the start"


class EventQueueClears(_AboutEvent):
    """The queue of ``event`` clears within ``within_min`` of the event's end."""

    kind: Literal["event_queue_clears"]
    within_min: Minutes

    def default_text(self) -> str:
        """E.g. ``The queue behind incident clears within 30 min of its end``."""
        return f"The queue behind {self.event} clears within {self.within_min:g} min of its end"

    def expected(self) -> str:
        """E.g. ``cleared <= 30 min after the end``."""
        return f"cleared <= {self.within_min:g} min after the end"


class EventTailReaches(_AboutEvent):
    """The queue of ``event`` reaches back to ``position_m`` (m from the entrance)."""

    kind: Literal["event_tail_reaches"]
    position_m: Position

    def default_text(self) -> str:
        """E.g. ``The queue behind incident reaches back to 44.0 km``."""
        return f"The queue behind {self.event} reaches back to {self.position_m / 1e3:.1f} km"

    def expected(self) -> str:
        """E.g. ``tail at or upstream of 44.0 km``."""
        return f"tail at or upstream of {self.position_m / 1e3:.1f} km"


KINDS: dict[str, type[_Entry]] = {
    "never_jams": NeverJams,
    "onset_window": OnsetWindow,
    "jam_reaches": JamReaches,
    "rise_reaches": RiseReaches,
    "variant_free": VariantFree,
    "variant_jam_remains": VariantJamRemains,
    "event_queue_forms": EventQueueForms,
    "event_queue_clears": EventQueueClears,
    "event_tail_reaches": EventTailReaches,
}
"""Every kind by its ``kind`` value."""


def _parse(value: Any) -> _Entry:  # noqa: ANN401 - any parsed TOML value may arrive here
    """Validate one entry by its kind (faults keep the entry's own field names)."""
    if isinstance(value, _Entry):
        return value
    if not isinstance(value, dict):
        msg = "must be a table with a kind (see docs/topology.md)"
        raise ValueError(msg)  # noqa: TRY004 - pydantic turns only ValueError into a fault
    kind = value.get("kind")
    model = KINDS.get(kind) if isinstance(kind, str) else None
    if model is None:
        msg = f"kind: unknown kind {kind!r}; known kinds: {', '.join(KINDS)}"
        raise ValueError(msg)
    return model.model_validate(value)


def _dump(entry: _Entry, info: SerializationInfo) -> dict[str, Any]:
    """Serialise an entry as its own kind (the union alone does not know which it is)."""
    return entry.model_dump(mode=info.mode)


Expectation = Annotated[
    NeverJams
    | OnsetWindow
    | JamReaches
    | RiseReaches
    | VariantFree
    | VariantJamRemains
    | EventQueueForms
    | EventQueueClears
    | EventTailReaches,
    PlainValidator(_parse),
    PlainSerializer(_dump),
]
"""One entry of ``[[expectations]]``, any kind."""


def variant_fault(variant: str, *, has_toll: bool) -> str:
    """Why ``variant`` cannot apply to a road (empty when it can)."""
    if variant not in VARIANT_NEEDS:
        return f"unknown variant {variant!r}; known ones: {', '.join(VARIANT_NEEDS)}"
    if VARIANT_NEEDS[variant] == "a toll booth" and not has_toll:
        return f"variant {variant!r} does not apply: the road has no toll booth"
    return ""


QUEUE_EVENT_KINDS = ("lane_closure", "speed_limit")
"""The event kinds whose queue the event expectations judge (a ramp closure has none)."""


def check_expectations(
    expectations: tuple[_Entry, ...],
    detector_ids: set[str],
    *,
    has_toll: bool,
    event_kinds: Mapping[str, str] | None = None,
    road_m: float | None = None,
) -> None:
    """Cross-check against the road: ValueError("expectations[i].field: what is wrong").

    ``event_kinds`` maps each named event of the road to its kind; ``road_m`` is the
    road's length (m), which positions must not pass.
    """
    events = event_kinds or {}
    for index, entry in enumerate(expectations):
        where = f"expectations[{index}]"
        for name in entry.detectors_named():
            if name not in detector_ids:
                field = _field_naming(entry, name)
                msg = f"{where}.{field}: no detector {name!r} in this topology"
                raise ValueError(msg)
        fault = _own_fault(entry)
        if fault:
            raise ValueError(f"{where}.{fault}")
        if isinstance(entry, _UnderVariant | _AboutEvent) and entry.under_variant is not None:
            fault = variant_fault(entry.under_variant, has_toll=has_toll)
            if fault:
                msg = f"{where}.variant: {fault}"
                raise ValueError(msg)
        if isinstance(entry, _AboutEvent):
            fault = event_fault(entry, events)
            if fault:
                msg = f"{where}.event: {fault}"
                raise ValueError(msg)
        if (
            isinstance(entry, EventTailReaches)
            and road_m is not None
            and entry.position_m > road_m + POSITION_TOLERANCE_M
        ):
            msg = (
                f"{where}.position_m: {entry.position_m:g} m is off the road (length {road_m:g} m)"
            )
            raise ValueError(msg)


def _own_fault(entry: _Entry) -> str:
    """'field: what is wrong' with the entry's own fields ('' if nothing)."""
    if isinstance(entry, OnsetWindow):
        if entry.to_min < entry.from_min:
            return f"to_min: {entry.to_min:g} is before from_min ({entry.from_min:g})"
        if entry.after == entry.detector:
            return f"after: {entry.after!r} is the detector itself; name another detector"
    if isinstance(entry, _Reaches) and entry.from_detector == entry.to_detector:
        return f"to_detector: {entry.to_detector!r} is the same detector as from_detector"
    return ""


def event_fault(entry: _AboutEvent, event_kinds: Mapping[str, str]) -> str:
    """Why ``entry.event`` names no event with a queue in a road of ``event_kinds`` ('' if ok).

    Under a variant, the events it adds (:data:`VARIANT_EVENTS`) count too.
    """
    added = VARIANT_EVENTS.get(entry.variant, {}) if entry.variant is not None else {}
    kinds = {**event_kinds, **added}
    kind = kinds.get(entry.event)
    if kind is None:
        named = ", ".join(repr(n) for n in kinds) or "none"
        road = f"the road of variant {entry.variant!r}" if entry.variant else "this topology"
        return f"no event named {entry.event!r} in {road} (named events: {named})"
    if kind not in QUEUE_EVENT_KINDS:
        return f"event {entry.event!r} is a {kind}: only a lane closure or speed limit has a queue"
    return ""


def _field_naming(entry: _Entry, detector: str) -> str:
    """The field of ``entry`` that names ``detector``."""
    for field in ("detectors", "detector", "after", "from_detector", "to_detector"):
        value = getattr(entry, field, None)
        if value == detector or (isinstance(value, tuple) and detector in value):
            return field
    return "detectors"
