"""Test-session setup shared by tests/ and the doctests in src/.

Every test run builds its catalogs in a fresh temporary cache, never in the
user's, so the build path itself is exercised on every run.  Tests add lines to
the "Boresight measurements" section at the end of the run through the
``report`` fixture, so the numbers an issue asks for are printed with the
command that measures them (``make test``).
"""

import os
import shutil
import tempfile

import pytest

_MEASUREMENTS: list[str] = []


def pytest_configure(config):
    config._boresight_cache = tempfile.mkdtemp(prefix="boresight-test-cache-")
    os.environ["BORESIGHT_CACHE_DIR"] = config._boresight_cache


def pytest_unconfigure(config):
    shutil.rmtree(getattr(config, "_boresight_cache", ""), ignore_errors=True)


@pytest.fixture(scope="session")
def report():
    """Return a function that records a measurement line for the end-of-run summary."""
    return _MEASUREMENTS.append


def pytest_terminal_summary(terminalreporter):
    if _MEASUREMENTS:
        terminalreporter.section("Boresight measurements")
        for line in _MEASUREMENTS:
            terminalreporter.write_line(line)
