"""numba's cache falls back to a writable directory where the install is read-only."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from mchca.ca import jit_cache as _jit_cache

if TYPE_CHECKING:
    import pytest

UNWRITABLE = Path("/dev/null/mchca")  # below a device file: nothing can be created there


def test_a_writable_package_keeps_numbas_own_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert _jit_cache.cache_dir() is None


def test_a_read_only_install_caches_in_the_users_cache(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(_jit_cache, "_PACKAGE_DIR", UNWRITABLE)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert _jit_cache.cache_dir() == tmp_path / "mchca" / "numba"


def test_without_a_writable_home_it_caches_in_the_temporary_directory(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(_jit_cache, "_PACKAGE_DIR", UNWRITABLE)
    monkeypatch.setenv("XDG_CACHE_HOME", str(UNWRITABLE / "cache"))
    monkeypatch.setattr(_jit_cache, "_temp_cache", lambda: tmp_path / "numba")
    assert _jit_cache.cache_dir() == tmp_path / "numba"


def test_a_users_own_setting_wins(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/somewhere")
    monkeypatch.setattr(_jit_cache, "_PACKAGE_DIR", UNWRITABLE)
    assert _jit_cache.cache_dir() is None
