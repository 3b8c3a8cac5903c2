"""Loading a topology: the file (or the packaged default), ``--set`` overrides, validation.

Every fault becomes a :class:`~mchca.TopologyError` naming the file, the entry and the field.
"""

from __future__ import annotations

import copy
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from mchca.errors import TopologyError
from mchca.files import InputError, check_input_file
from mchca.topology.feasibility import check_sumo_twin
from mchca.topology.messages import first_error, model_at, unknown_entry
from mchca.topology.schema import Topology

if TYPE_CHECKING:
    from collections.abc import Mapping

DEFAULT_TOPOLOGY = "mexico_cuernavaca.toml"
"""Package-data file used when no topology is given (the paper's DI2 direction)."""

EXAMPLE_TOPOLOGY = "example_toll.toml"
"""Small package-data example: 5 km, one lane, a toll booth."""


class VariedData(dict[str, Any]):
    """A raw topology mapping that a what-if changed, knowing which entries it added.

    A fault of such an entry is the variant's, not the file's: the loader says so.
    """

    def __init__(
        self, data: Mapping[str, Any], variant: str, first_added: Mapping[str, int]
    ) -> None:
        """``first_added``: list name -> index of the first entry the variant appended."""
        super().__init__(data)
        self.variant = variant
        self.first_added = dict(first_added)

    def blame(self, error: TopologyError) -> TopologyError:
        """``error`` told as the variant's when it is about an entry the variant added."""
        for name, first in self.first_added.items():
            found = re.match(rf"{re.escape(name)}\[(\d+)\]", error.entry)
            if found is None or int(found.group(1)) < first:
                continue
            added = self.get(name, [])[int(found.group(1))]
            label = added.get("id") or added.get("name") if isinstance(added, dict) else None
            what = f"{found.group(0)} ({label!r})" if label else found.group(0)
            message = f"variant {self.variant!r} adds {what}, which does not fit this road: "
            return TopologyError(error.source, error.entry, message + error.message)
        return error


def topology_from_dict(
    data: Mapping[str, Any], source: str = "<dict>", *, sumo_twin: bool = False
) -> Topology:
    """Validate a parsed topology mapping; ``source`` names it in errors.

    ``sumo_twin``: also refuse what only the SUMO twin cannot build (:func:`check_sumo_twin`).
    """
    try:
        topology = Topology.model_validate(data)
    except ValidationError as err:
        error = first_error(source, err)
        raise (data.blame(error) if isinstance(data, VariedData) else error) from None
    if sumo_twin:
        check_sumo_twin(topology, source)
    return topology


def _read_text(file: Path) -> str:
    """The file's text (UTF-8, a leading byte-order mark dropped), or a TopologyError."""
    source = str(file)
    try:
        check_input_file(file, "topology file")  # a pipe or device would block the read
    except InputError as err:
        raise TopologyError(source, "", err.detail) from None
    try:
        raw = file.read_bytes()
    except OSError as err:
        raise TopologyError(source, "", f"cannot read it ({err.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        msg = (
            f"not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start}); save it as UTF-8"
        )
        raise TopologyError(source, "", msg) from None
    return text.removeprefix("\ufeff")


def read_topology_dict(path: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """The raw mapping of a topology file (or the packaged default) and its display name."""
    if path is None:
        text = resources.files("mchca.data").joinpath(DEFAULT_TOPOLOGY).read_text("utf-8")
        source = f"<default: {DEFAULT_TOPOLOGY}>"
    else:
        source = str(path)
        text = _read_text(Path(path))
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as err:
        raise TopologyError(source, "", f"not valid TOML: {err}") from None


def packaged_topology_path(name: str) -> Path:
    """Filesystem path of a packaged topology (``mexico_cuernavaca.toml``, ...)."""
    return Path(str(resources.files("mchca.data").joinpath(name)))


def apply_overrides(
    data: Mapping[str, Any], overrides: Mapping[str, str], source: str
) -> dict[str, Any]:
    """Apply ``KEY=VALUE`` overrides (dotted keys, list indices as numbers) to a copy.

    Values are parsed as TOML values (``3``, ``0.25``, ``true``, ``"queue"``); a bare word
    that is not valid TOML is taken as a string. A key that does not name an existing entry
    (or a known optional one) is an error; the value is checked with the whole topology.
    """
    result: dict[str, Any] = copy.deepcopy(dict(data))
    for key, raw in overrides.items():
        value = parse_value(raw)
        parts = key.split(".")
        node: Any = result
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    parent = ".".join(parts[:depth])
                    msg = (
                        f"override: no such list entry {where!r} ({parent!r} has {len(node)}, "
                        "numbered from 0)"
                    )
                    raise TopologyError(source, key, msg)
                index = int(part)
                if last:
                    node[index] = value
                else:
                    node = node[index]
            elif isinstance(node, dict):
                if part not in node and not _is_known_field(parts[: depth + 1]):
                    raise TopologyError(source, key, _unknown_override(parts[: depth + 1]))
                if last:
                    node[part] = value
                else:
                    node = node.setdefault(part, {})
            else:
                msg = f"override: {where!r} is a value, not a table or list"
                raise TopologyError(source, key, msg)
    return result


def _unknown_override(parts: list[str]) -> str:
    loc = tuple(int(p) if p.isdigit() else p for p in parts)
    return f"override: {unknown_entry(loc)}"


def _is_known_field(parts: list[str]) -> bool:
    """Whether a dotted path names a field of the schema (for entries left to defaults)."""
    names = [p for p in parts if not p.isdigit()]
    model = model_at(tuple(names[:-1]))
    return model is not None and names[-1] in model.model_fields


def parse_value(raw: str) -> object:
    """A ``--set`` value as TOML reads it (a number, boolean, list...), else the text."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def load_topology(
    path: str | Path | None = None,
    overrides: Mapping[str, str] | None = None,
    *,
    sumo_twin: bool = False,
) -> Topology:
    """Load and validate a topology file (the packaged default when ``path`` is None).

    ``overrides`` maps dotted keys to values, as the CLI's ``--set KEY=VALUE`` does.
    ``sumo_twin``: also refuse what only the SUMO twin cannot build (:func:`check_sumo_twin`).
    """
    data, source = read_topology_dict(path)
    if overrides:
        data = apply_overrides(data, overrides, source)
    return topology_from_dict(data, source, sumo_twin=sumo_twin)
