"""Suite-wide fixtures."""

from __future__ import annotations

import multiprocessing

import pytest


@pytest.fixture(autouse=True)
def _restore_start_method():
    """Importing torchrl sets multiprocessing's global start method to "spawn"
    (torchrl/__init__.py); a test that imports it would change how every later test's process
    pools start (a spawned study worker re-imports the registries, so an algorithm a test
    registered with monkeypatch is unknown there).  Each test leaves the start method as it
    found it."""
    before = multiprocessing.get_start_method(allow_none=True)
    yield
    if multiprocessing.get_start_method(allow_none=True) != before:
        multiprocessing.set_start_method(before, force=True)
