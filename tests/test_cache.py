"""The catalog cache: a corrupt, stale or half-written cache is detected and
rebuilt, never silently used; a valid one is loaded memory-mapped."""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from boresight.api import DEG, InputError, load_catalog


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A private cache holding the paper's catalogs, built once for this module."""
    cache_dir = tmp_path_factory.mktemp("built")
    return cache_dir, load_catalog(cache_dir=cache_dir)


@pytest.fixture
def cache(built, tmp_path):
    """A copy of the built cache that a test may damage, and the catalog it holds."""
    cache_dir, catalog = built
    folder = Path(catalog.info.cache_path)
    shutil.copytree(folder, tmp_path / folder.name)
    return tmp_path, catalog


def test_second_load_uses_the_cache_memory_mapped(built, cache):
    assert built[1].info.status == "built"
    cache_dir, first = cache
    again = load_catalog(cache_dir=cache_dir)
    assert again.info.status == "loaded"
    assert isinstance(again.pairs.separation_rad.base, np.memmap)  # a view of the file
    np.testing.assert_array_equal(again.pairs.first, first.pairs.first)
    np.testing.assert_array_equal(again.stars.ra_rad, first.stars.ra_rad)
    # Nothing half-written is left beside the cache folder.
    assert [p.name for p in cache_dir.iterdir()] == [os.path.basename(first.info.cache_path)]


def _flip_a_byte(path, offset_fraction=0.5):
    data = bytearray(path.read_bytes())
    data[int(len(data) * offset_fraction)] ^= 0x01
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", ["flip pair byte", "flip star byte", "truncate",
                                    "delete array", "garbage manifest", "stale source"])
def test_damaged_cache_is_detected_and_rebuilt(cache, damage):
    cache_dir, fresh = cache
    folder = cache_dir / os.path.basename(fresh.info.cache_path)
    manifest_path = folder / "manifest.json"
    if damage == "flip pair byte":
        _flip_a_byte(folder / "pair_first.npy")
    elif damage == "flip star byte":
        _flip_a_byte(folder / "star_dec_rad.npy", 0.9)
    elif damage == "truncate":
        with open(folder / "pair_first.npy", "r+b") as stream:
            stream.truncate(1000)
    elif damage == "delete array":
        (folder / "pair_separation_rad.npy").unlink()
    elif damage == "garbage manifest":
        manifest_path.write_text("{not json")
    elif damage == "stale source":
        manifest = json.loads(manifest_path.read_text())
        manifest["sources_sha256"]["gaia"] = "0" * 64
        manifest_path.write_text(json.dumps(manifest))

    rebuilt = load_catalog(cache_dir=cache_dir)
    assert rebuilt.info.status.startswith("rebuilt: ")
    expected_word = {"stale source": "stale", "garbage manifest": "unreadable"}.get(damage,
                                                                                    "corrupt")
    assert expected_word in rebuilt.info.status
    np.testing.assert_array_equal(rebuilt.pairs.first, fresh.pairs.first)
    np.testing.assert_array_equal(rebuilt.pairs.separation_rad, fresh.pairs.separation_rad)
    np.testing.assert_array_equal(rebuilt.stars.dec_rad, fresh.stars.dec_rad)
    assert load_catalog(cache_dir=cache_dir).info.status == "loaded"


def test_other_parameters_get_their_own_cache(tmp_path):
    narrow = load_catalog(6.0, 5 * DEG, cache_dir=tmp_path)
    assert narrow.info.status == "built"
    assert np.all(narrow.bright.g_mag < 6.0)
    assert narrow.pairs.separation_rad[-1] < 5 * DEG
    assert len(list(tmp_path.iterdir())) == 1
    assert load_catalog(6.0, 5 * DEG, cache_dir=tmp_path).info.status == "loaded"


def test_rebuild_on_request(cache):
    cache_dir, _ = cache
    assert load_catalog(cache_dir=cache_dir, rebuild=True).info.status == "built"


@pytest.mark.parametrize("mag_limit,separation", [(11.0, 10 * DEG), (7.5, 0.0),
                                                  (7.5, 31 * DEG), (float("nan"), 10 * DEG)])
def test_impossible_parameters_raise(tmp_path, mag_limit, separation):
    with pytest.raises(InputError):
        load_catalog(mag_limit, separation, cache_dir=tmp_path)
