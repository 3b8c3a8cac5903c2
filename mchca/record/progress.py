"""The progress bar of a long run: ``tqdm`` on stderr, or a stand-in that shows nothing."""

from __future__ import annotations

from typing import Any, Protocol, Self


class ProgressBar(Protocol):
    """What a run asks of its progress bar (a ``tqdm``, or :func:`progress_bar`'s stand-in)."""

    def update(self, n: float = 1) -> bool | None:
        """Advance the bar by ``n``."""

    def __enter__(self) -> object:
        """Show the bar."""

    def __exit__(self, *exc: object) -> None:
        """Close the bar."""


class _NoProgress:
    """A progress bar that shows nothing: ``tqdm(disable=True)`` without importing tqdm."""

    def update(self, n: float = 1) -> None:
        """Nothing to show."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        """Nothing to close."""


def progress_bar(*, enabled: bool, **options: Any) -> ProgressBar:  # noqa: ANN401 - tqdm's
    """``tqdm(**options)`` on stderr where ``enabled``; else a silent stand-in.

    A quiet run never imports tqdm (17 ms of ``mchca run --quiet``).
    """
    if not enabled:
        return _NoProgress()
    from tqdm import tqdm  # noqa: PLC0415 - only a run that shows progress needs it

    bar: ProgressBar = tqdm(**options)
    return bar
