"""Child processes that leave Ctrl-C to the process that started them."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator


@contextlib.contextmanager
def ctrl_c_left_to_parent() -> Iterator[None]:
    """Processes started inside ignore Ctrl-C for life: the parent ends them in order.

    The terminal sends Ctrl-C to the whole process group: a child would die mid-start or
    print its own KeyboardInterrupt traceback. An ignored signal stays ignored through
    fork and exec, whichever thread forks (Dask's cluster forks its workers from its own);
    a blocked one would not (a spawned Python unblocks it). A Ctrl-C while the children
    start is lost. Only the main thread may change handlers: elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
