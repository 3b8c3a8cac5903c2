"""Garbage-collector settings of the ``mchca`` process.

Why: a command loads numba, pydantic (most commands pandas too) and its topology, millions
of objects that live until the process ends. Python's collector would walk them again and
again during the run and once more at exit, to free nothing: the default ``mchca run`` spent
0.081 s in collections during the run (0.011 s with what it loaded first frozen) and 0.2 s in
the collection at exit.
"""

from __future__ import annotations

import atexit
import gc
from contextlib import contextmanager
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator


@contextmanager
def loading_uncollected() -> Iterator[None]:
    """No collection while the block loads; everything alive after it is frozen (gc.freeze)."""
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.enable()


@contextmanager
def unfrozen_after() -> Iterator[None]:
    """Frozen objects go back to the collector when the block ends.

    For a caller of ``main()`` that goes on in the same process (the tests).
    """
    try:
        yield
    finally:
        gc.unfreeze()


def skip_exit_collection() -> None:
    """Spare the interpreter's last garbage collection when this process ends.

    Objects frozen by ``gc.freeze`` (an exit function) are left to the operating system;
    every file the command wrote is closed by then.
    """
    atexit.unregister(gc.freeze)  # once, however often main() runs in one process
    atexit.register(gc.freeze)
