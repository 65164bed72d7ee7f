"""The on-disk cache of built catalogs: checksummed, versioned, written atomically.

One folder per set of build parameters under the cache directory
(``$BORESIGHT_CACHE_DIR``, else the user cache directory from platformdirs).
Each folder holds ``.npy`` arrays and a ``manifest.json`` naming the parameters,
the source catalog's SHA-256, the format version and the SHA-256 of every
array.  A folder whose manifest or arrays do not check out is *stale* or
*corrupt*: :func:`read_cached` says why and the caller rebuilds it; nothing is
ever used unchecked.  Folders are written beside their final place and renamed
into it, so a reader never sees half a cache.
"""

import hashlib
import json
import logging
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

CACHE_FORMAT = 1
"""Version of the cache layout; a folder of another version is rebuilt."""

MANIFEST = "manifest.json"


def default_cache_dir() -> Path:
    """Return ``$BORESIGHT_CACHE_DIR`` if set, else the platform's user cache folder."""
    env = os.environ.get("BORESIGHT_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("boresight", appauthor=False))


def sha256_of(path: Path) -> str:
    """Return the hex SHA-256 of a file, read in 8 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        while block := stream.read(8 << 20):
            digest.update(block)
    return digest.hexdigest()


@dataclass(frozen=True)
class CacheRead:
    """What :func:`read_cached` found: arrays and manifest, or why not."""

    arrays: dict[str, np.ndarray] | None
    manifest: dict | None
    problem: str | None


def read_cached(folder: Path, expected: dict) -> CacheRead:
    """Load and verify the arrays of a cache folder.

    Parameters
    ----------
    folder : pathlib.Path
        The cache folder.
    expected : dict
        Manifest entries that must match exactly (format, parameters, source
        checksum); any difference makes the folder stale.

    Returns
    -------
    CacheRead
        ``problem`` is None when every check passed, else a sentence saying
        what failed (``"not built"`` when the folder does not exist).
    """
    manifest_path = folder / MANIFEST
    if not manifest_path.exists():
        return CacheRead(None, None, "not built")
    try:
        manifest = json.loads(manifest_path.read_text())
        files = manifest["files"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return CacheRead(None, None, f"unreadable manifest ({exc})")
    for key, value in expected.items():
        if manifest.get(key) != value:
            return CacheRead(None, manifest, f"stale: {key} was {_short(manifest.get(key))}, "
                                             f"is now {_short(value)}")
    arrays = {}
    for name, entry in files.items():
        path = folder / f"{name}.npy"
        try:
            if sha256_of(path) != entry["sha256"]:
                return CacheRead(None, manifest, f"corrupt: checksum of {path.name} differs")
            arrays[name] = np.load(path, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            return CacheRead(None, manifest, f"corrupt: cannot read {path.name} ({exc})")
    return CacheRead(arrays, manifest, None)


def write_cached(folder: Path, arrays: dict[str, np.ndarray], manifest: dict) -> dict:
    """Write ``arrays`` and their manifest into ``folder``, atomically.

    The folder is built under a temporary name beside it and renamed into
    place; an older folder of that name is replaced.  Returns the manifest as
    written (with the file checksums added).
    """
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        files = {}
        for name, array in arrays.items():
            path = staging / f"{name}.npy"
            np.save(path, np.ascontiguousarray(array), allow_pickle=False)
            files[name] = {
                "sha256": sha256_of(path),
                "bytes": path.stat().st_size,
                "dtype": str(array.dtype),
                "shape": list(array.shape),
            }
        manifest = {**manifest, "files": files}
        (staging / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
        _swap_into_place(staging, folder)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return manifest


def folder_bytes(folder: Path) -> int:
    """Return the total size in bytes of the files in a cache folder, those of the
    folders in it included (a catalog's stored pattern indices)."""
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) if folder.exists() else 0


def _swap_into_place(staging: Path, folder: Path) -> None:
    retired = None
    if folder.exists():
        retired = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old.", dir=folder.parent))
        os.replace(folder, retired / "old")
    try:
        os.replace(staging, folder)
    except OSError:
        # Another process put a folder in place meanwhile; theirs is as good.
        log.info("cache folder %s appeared while building; keeping it", folder)
    if retired is not None:
        shutil.rmtree(retired, ignore_errors=True)


def _short(value, width: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."
