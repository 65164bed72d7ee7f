"""Fixtures of the test suite: the real catalog, and the real data folder."""

import os
from pathlib import Path

import pytest

from boresight.api import load_catalog

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def catalog():
    """The catalogs with the paper's parameters, built once per session."""
    return load_catalog()


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The real frames and telemetry: ``$BORESIGHT_DATA``, default ``../shared/data``.

    Missing data skips the test on a user's machine, and fails it under CI.
    """
    path = Path(os.environ.get("BORESIGHT_DATA", REPO.parent / "shared" / "data"))
    if not path.is_dir():
        message = (f"real data folder {path} not found; set BORESIGHT_DATA to the folder "
                   "holding frames/ and telemetry/")
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    return path
