"""Fixtures of the real detector data (tests/observed_sets.py reads them in place)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest
from observed_sets import A5, A9, OBSERVED, RealSet, observed_set, real_set

if TYPE_CHECKING:
    from pathlib import Path


@pytest.fixture(params=[A9, A5])
def real(request: pytest.FixtureRequest) -> RealSet:
    """Each real set in turn."""
    return real_set(request.param)


@pytest.fixture
def a9() -> RealSet:
    """The A9 set (Munich-bound, 29 Oct 1998)."""
    return real_set(A9)


@pytest.fixture
def a5() -> RealSet:
    """The A5 set (Frankfurt-bound, 11 Jun 2001)."""
    return real_set(A5)


@pytest.fixture
def observed_root() -> Path:
    """The folder of the real sets (checked present: fail under CI=true, else skip)."""
    observed_set(A9)
    observed_set(A5)
    return OBSERVED
