"""Shared fixtures: the navfi command line the Python package is compared with."""

import os
import pathlib
import shutil

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def navfi_bin() -> str:
    """The navfi binary: $NAVFI_BIN, else the workspace's debug or release build."""
    for candidate in (os.environ.get("NAVFI_BIN"), ROOT / "target/debug/navfi", ROOT / "target/release/navfi", shutil.which("navfi")):
        if candidate and pathlib.Path(candidate).is_file():
            return str(candidate)
    pytest.fail("no navfi binary: build it (cargo build) or set NAVFI_BIN")
