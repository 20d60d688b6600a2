"""Shared fixtures of the hardening tests (fuzzing, cache and write faults)."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

from ._docs import MESH_FILE, MESH_TEXT


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: long-running soak/property runs (still run in CI)")


@pytest.fixture(scope="module")
def fuzz_folder():
    """A folder for fuzzed scene files, in RAM when /dev/shm is there (the fuzz loop writes ~3 files per
    example; the disk is not what is under test), holding the mesh file the valid documents may use."""
    shm = Path("/dev/shm")
    ram = shm.is_dir() and os.access(shm, os.W_OK)
    root = Path(tempfile.mkdtemp(prefix="chekhov-fuzz-", dir=shm if ram else None))
    (root / MESH_FILE).write_text(MESH_TEXT)
    yield root
    shutil.rmtree(root, ignore_errors=True)
