"""Package surfaces that import each public name from its module on first use.

A command then imports only what it runs: ``mchca run`` never loads pandas, and
``mchca sumo --help`` reads sumo_net's choices without SUMO's readers. Each package keeps
its table (public name -> module under the package) beside typed imports for checkers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, MutableMapping, Sequence


def lazy_surface(
    package: str,
    module_of: Mapping[str, str],
    namespace: MutableMapping[str, object],
    public: Sequence[str],
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The package's ``__getattr__`` and ``__dir__`` (PEP 562) over its table of names."""

    def get(name: str) -> object:
        """A public name, imported from its module on first use and kept after."""
        module = module_of.get(name)
        if module is None:
            msg = f"module {package!r} has no attribute {name!r}"
            raise AttributeError(msg)
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def names() -> list[str]:
        """The package's own names and every public one (imported yet or not)."""
        return sorted({*namespace, *public})

    return get, names
