"""Errors that reach a user: each renders as one line naming the file, the entry and the fault."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path


class MchcaError(Exception):
    """Base class of the errors the CLI turns into one line and exit status 2."""


class TopologyError(MchcaError):
    """A topology file (or an override of it) is wrong.

    ``source`` is the file (or ``<default>``), ``entry`` the dotted path of the faulty
    entry (``sections[2].lanes``), ``message`` what is wrong and, where possible, what to do.
    """

    def __init__(self, source: str | Path, entry: str, message: str) -> None:
        self.source = str(source)
        self.entry = entry
        self.message = message
        where = f"{self.source}: {entry}: " if entry else f"{self.source}: "
        super().__init__(where + message)


class OptionError(MchcaError):
    """A command-line option or API argument is wrong.

    ``option`` names the argument in the library's words (``warmup``, ``seed``), so that
    the command line can name its own flag; the message never names a flag itself.
    """

    def __init__(self, message: str, option: str | None = None) -> None:
        self.option = option
        super().__init__(message)


class DataError(MchcaError):
    """An input data file (detector data, a station table or map) is wrong.

    The message names the file, the row and the column, and what is wrong.
    """


class OutputError(MchcaError):
    """An output path that cannot be used (a file, the root, not writable)."""


class OutputExistsError(OutputError):
    """The output directory exists and is not empty, and replacing it was not asked for."""

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        super().__init__(f"{self.path}: the output directory exists and is not empty")


class RunDirError(MchcaError):
    """A run directory (or one of its files) is missing, damaged or incomplete."""


class SumoError(MchcaError):
    """SUMO is missing, or could not load or run the generated files."""
