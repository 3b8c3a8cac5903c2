"""Pydantic's validation errors as one line a user reads: the entry, then the fault.

A misspelt key gets the closest known name of its table; a type error says what the entry
must be, with the value given.
"""

from __future__ import annotations

import difflib
from typing import TYPE_CHECKING

from pydantic import BaseModel

from mchca.errors import TopologyError
from mchca.topology.schema import Topology

if TYPE_CHECKING:
    from pydantic import ValidationError

_UNION_TAGS = frozenset({"int", "float", "str", "bool", "none"})
"""Location parts pydantic adds for the members of a union (not entries of the file)."""
_UNION_TAG_PREFIXES = ("function-", "tagged-union[", "literal[")


def _format_loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in _UNION_TAGS or part.startswith(_UNION_TAG_PREFIXES):
            continue
        else:
            out += f".{part}" if out else part
    return out


def model_at(loc: tuple[int | str, ...]) -> type[BaseModel] | None:
    """The schema model that holds the entry at ``loc`` (list indices skipped)."""
    model: type[BaseModel] | None = Topology
    for part in loc:
        if isinstance(part, int):
            continue
        if model is None or part not in model.model_fields:
            return None
        model = _model_of(model.model_fields[part].annotation)
    return model


def unknown_entry(loc: tuple[int | str, ...]) -> str:
    """'unknown entry', with the closest known name of the same table when one is close."""
    model = model_at(loc[:-1])
    known = list(model.model_fields) if model is not None else []
    by_lower = {name.lower(): name for name in known}
    close = difflib.get_close_matches(str(loc[-1]).lower(), by_lower, n=1, cutoff=0.6)
    if close:
        return f"unknown entry; did you mean {by_lower[close[0]]!r}?"
    if known:
        return f"unknown entry; the known ones here are {', '.join(known)}"
    return "unknown entry; see docs/topology.md"


_TYPE_MESSAGES = {
    "float_type": "must be a number",
    "int_type": "must be a whole number (no decimal point, no quotes)",
    "bool_type": "must be true or false (no quotes)",
    "string_type": "must be a quoted string",
    "finite_number": "must be a finite number",
    "tuple_type": "must be a list of entries ([[...]] tables or [...])",
    "model_type": "must be a table ([...] or {...})",
    "model_attributes_type": "must be a table ([...] or {...})",
    "too_short": "must have at least one entry",
}


def first_error(source: str, err: ValidationError) -> TopologyError:
    """The first fault of ``err`` as a :class:`TopologyError` on ``source``, in plain words."""
    errors = err.errors(include_url=False)
    # A misspelt key also makes its correct spelling "missing": report the misspelling.
    first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    entry = _format_loc(tuple(first["loc"]))
    message = str(first["msg"])
    given = first.get("input")
    if first["type"] == "extra_forbidden":
        message = unknown_entry(tuple(first["loc"]))
    elif first["type"] == "missing":
        message = "required entry is missing"
    elif message.startswith("Value error, "):
        message = message.removeprefix("Value error, ")
        head, sep, rest = message.partition(": ")
        if sep and " " not in head:
            entry = f"{entry}.{head}" if entry else head
            message = rest
    else:
        message = _TYPE_MESSAGES.get(first["type"], message)
        if not isinstance(given, dict | list):
            message = f"{message} (got {given!r})"
    return TopologyError(source, entry, message)


def _model_of(annotation: object) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_of(arg)
        if found is not None:
            return found
    return None
