"""What the benchmark scripts share: where the real data is, and the versions measured."""

import os
import sys
from importlib import metadata
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def data_dir(script: str) -> Path:
    """BORESIGHT_DATA, or ../shared/data beside the repository; exit if it is missing."""
    path = Path(os.environ.get("BORESIGHT_DATA", REPO.parent / "shared" / "data")).resolve()
    if not (path / "frames").is_dir():
        sys.exit(f"{script}: no frames/ under {path}; set BORESIGHT_DATA to the data dir "
                 "that holds frames/tetra3 and frames/openstartracker")
    return path


def version(package: str) -> str:
    """The installed version of ``package``, or "not installed"."""
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"
