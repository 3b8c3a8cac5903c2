"""The parser class of every ``mchca`` command: one-line errors, help with examples."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, Any, NoReturn

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

EXIT_USAGE = 2
"""Exit status of every fault a user can cause: a bad option, topology file or path."""


class CommandParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit status 2.

    A command may add its options only when it parses (:meth:`add_options_on_use`).
    """

    _pending_options: Callable[[CommandParser], None] | None = None

    def error(self, message: str) -> NoReturn:
        """One line on stderr naming the command's help, then exit status 2."""
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(EXIT_USAGE)

    def add_options_on_use(self, add_options: Callable[[CommandParser], None]) -> None:
        """Add this command's options with ``add_options`` when it parses, not before.

        For options whose choices come from a package that every other command should not
        load: ``sumo_net`` takes 1.8 s to import, and ``mchca run`` and ``mchca --help``
        never load it.
        """
        self._pending_options = add_options

    def parse_known_args(  # the argparse signature, whose overloads typeshed spells with Any
        self,
        args: Iterable[str] | None = None,
        namespace: Any = None,  # noqa: ANN401 - any namespace argparse accepts
    ) -> tuple[Any, list[str]]:
        """Parse as argparse does, once the pending options are added."""
        if self._pending_options is not None:
            add_options, self._pending_options = self._pending_options, None
            add_options(self)
        return super().parse_known_args(args, namespace)


if TYPE_CHECKING:
    Commands = argparse._SubParsersAction[CommandParser]  # noqa: SLF001 - argparse's own type


def help_formatter(prog: str) -> argparse.HelpFormatter:
    """Help text as written (descriptions and examples keep their lines), options aligned."""
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


def examples(*lines: str) -> str:
    """A help epilog: ``examples:`` and one indented command line each."""
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)
