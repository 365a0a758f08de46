"""Suite-wide fixtures."""

from __future__ import annotations

import multiprocessing

import pytest

#: multiprocessing's start method as the suite found it (before any test module is imported)
_START_METHOD = multiprocessing.get_start_method(allow_none=True)


def _restore() -> None:
    if multiprocessing.get_start_method(allow_none=True) != _START_METHOD:
        multiprocessing.set_start_method(_START_METHOD, force=True)


@pytest.fixture(autouse=True)
def _restore_start_method():
    """Importing torchrl sets multiprocessing's global start method to "spawn"
    (torchrl/__init__.py); a test (or test module) that imports it would change how every
    later test's process pools start (a spawned study worker re-imports the registries, so an
    algorithm a test registered with monkeypatch is unknown there).  Every test starts and
    ends with the start method the suite found."""
    _restore()
    yield
    _restore()
