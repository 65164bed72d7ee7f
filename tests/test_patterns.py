"""The pattern index (catalog/patterns.py): its stars, its triangles and its look-up,
each against the same thing made by brute force on the real catalog."""

import shutil
import time
from itertools import combinations

import numpy as np
import pytest

from boresight.api import angle_between
from boresight.catalog.patterns import canonical, look_up
from boresight.solve import join

# A 6.1° × 4.6° field (the openstartracker camera): the solve's own parameters for it.
FOCAL, WIDTH, HEIGHT = 13074.0, 1392, 1040
TOLERANCE = 3.0 / FOCAL


@pytest.fixture(scope="module")
def index(catalog):
    return catalog.pattern_index(0.5 * HEIGHT / FOCAL, 4, 0.6 * np.hypot(WIDTH, HEIGHT) / FOCAL,
                                 2 * TOLERANCE)


def test_the_pattern_stars_are_the_locally_brightest(catalog, index):
    """A bright-list star is a pattern star exactly when fewer than four brighter
    pattern stars lie within the radius of it."""
    vectors = catalog.bright.vectors
    pattern = index.pattern
    chosen = np.flatnonzero(pattern)
    rng = np.random.default_rng(1)
    for n in rng.choice(len(vectors), 3000, replace=False):
        brighter = chosen[chosen < n]
        near = np.sum(vectors[brighter] @ vectors[n] >= np.cos(index.radius_rad))
        assert pattern[n] == (near < 4), n
    # Evenly spread: tens to a frame, against hundreds of the bright list's in the
    # Milky Way.
    frames_on_sky = 4 * np.pi * FOCAL**2 / (WIDTH * HEIGHT)
    assert 5 < pattern.sum() / frames_on_sky < 20


def test_every_triangle_of_pattern_stars_is_listed_once(catalog, index):
    """Around three directions, the triangles of pattern stars with all sides up to
    the largest are those the index lists, each once, its vertices in the order of
    its sides |pq| ≥ |pr| ≥ |qr|, with those sides."""
    vectors = catalog.bright.vectors
    for direction in ([1.0, 0.2, 0.1], [-0.2, 0.3, 0.93], [0.1, -0.9, -0.4]):
        direction = np.array(direction) / np.linalg.norm(direction)
        near = np.flatnonzero(index.pattern & (vectors @ direction >= np.cos(np.radians(6))))
        assert len(near) > 20
        expected = set()
        for a, b, c in combinations(near, 3):
            sides = [angle_between(vectors[a], vectors[b]), angle_between(vectors[a], vectors[c]),
                     angle_between(vectors[b], vectors[c])]
            if max(sides) <= index.max_side_rad:
                expected.add(frozenset((a, b, c)))
        members = np.isin(index.stars, near).all(axis=1)
        listed = [frozenset(row) for row in index.stars[members].tolist()]
        assert len(listed) == len(set(listed)) and set(listed) == expected
        for (p, q, r), sides in zip(index.stars[members], index.sides[members], strict=True):
            np.testing.assert_allclose(sides, [angle_between(vectors[p], vectors[q]),
                                               angle_between(vectors[p], vectors[r]),
                                               angle_between(vectors[q], vectors[r])],
                                       atol=1e-12)
            assert sides[0] >= sides[1] >= sides[2]
    assert np.all(np.diff(index.keys) >= 0)


def test_canonical_order():
    for sides in ([3.0, 2.0, 1.0], [1.0, 3.0, 2.0], [2.0, 1.0, 3.0], [1.0, 1.0, 1.0]):
        p, q, r, s1, s2, s3 = canonical(10, 11, 12, *sides)
        side = {frozenset((10, 11)): sides[0], frozenset((10, 12)): sides[1],
                frozenset((11, 12)): sides[2]}
        assert (s1, s2, s3) == (side[frozenset((p, q))], side[frozenset((p, r))],
                                side[frozenset((q, r))])
        assert s1 >= s2 >= s3 and {p, q, r} == {10, 11, 12}


def test_the_radix_table_gives_each_keys_range_of_the_whole_binary_search(index):
    """A key's high part (``key >> shift``) brackets exactly the keys a binary search of
    all of them finds, for keys the index holds, keys it lacks and the last of the B³;
    the table is no longer than the keys."""
    starts, shift = index.radix
    keys, bins = index.keys, index.bins
    assert 1024 <= len(starts) - 1 <= max(len(keys), 1024) and starts[-1] == len(keys)
    rng = np.random.default_rng(7)
    probe = np.concatenate([rng.choice(keys, 20_000), rng.integers(0, bins**3, 20_000),
                            [bins**3 - 1]])
    first, last = starts[probe >> shift], starts[(probe >> shift) + 1]
    np.testing.assert_array_equal(first, np.searchsorted(keys, (probe >> shift) << shift))
    inside = [first[k] + np.searchsorted(keys[first[k]:last[k]], key)
              for k, key in enumerate(probe)]
    np.testing.assert_array_equal(inside, np.searchsorted(keys, probe))
    assert np.all(keys[first[last > first]] >> shift == probe[last > first] >> shift)


@pytest.mark.parametrize("relative", [0.0, 0.004])
def test_a_look_up_is_the_papers_d3_of_pattern_stars(catalog, index, relative):
    """:func:`patterns.look_up` of a triple gives the paper's D3 (the join of the whole
    pair catalog's windows, :func:`join.candidate_triangles`) less the triangles
    with a star that is not a pattern star or a side past the largest: on triangles
    of the index with their sides moved within the windows, in every order of their
    vertices, and on isosceles and random ones.  With a focal length tolerance
    (``relative``) each side s has its own window, TOLERANCE + relative·s, in both."""
    vectors, pairs = catalog.bright.vectors, catalog.pairs
    rng = np.random.default_rng(4)
    triples = []
    for k in rng.choice(len(index), 60, replace=False):
        triples.append(rng.permutation(index.stars[k]))
    for _ in range(20):  # random triples of pattern stars near each other
        star = rng.choice(np.flatnonzero(index.pattern))
        near = np.flatnonzero(index.pattern & (vectors @ vectors[star] >= np.cos(0.05)))
        if len(near) >= 3:
            triples.append(rng.choice(near, 3, replace=False))
    for k, (a, b, c) in enumerate(triples):
        sides = [angle_between(vectors[u], vectors[v]) for u, v in ((a, b), (a, c), (b, c))]
        d01, d02, d12 = (s + rng.uniform(-0.9, 0.9) * (TOLERANCE + relative * s) for s in sides)
        t01, t02, t12 = (TOLERANCE + relative * d for d in (d01, d02, d12))
        got = {tuple(row) for row in
               look_up(d01, d02, d12, TOLERANCE, relative, *index.arrays()).tolist()}
        w1 = pairs.window(d01 - t01, d01 + t01)
        w2 = pairs.window(d02 - t02, d02 + t02)
        w12 = pairs.window(d12 - t12 - 1e-9, d12 + t12 + 1e-9)
        d3 = join.candidate_triangles(pairs.first[w1], pairs.second[w1], pairs.first[w2],
                                         pairs.second[w2], pairs.first[w12], pairs.second[w12],
                                         vectors, np.cos(d12 + t12), np.cos(d12 - t12), 10**7)
        expected = {tuple(row) for row in d3.tolist()
                    if index.pattern[row].all()
                    and max(angle_between(vectors[row[0]], vectors[row[1]]),
                            angle_between(vectors[row[0]], vectors[row[2]]),
                            angle_between(vectors[row[1]], vectors[row[2]])) <= index.max_side_rad}
        assert got == expected
        if k < 60:  # a listed triangle is found from its own sides
            assert (a, b, c) in got


def test_a_pattern_index_is_kept_with_its_catalog_and_read_back(catalog, caplog):
    """A catalog from load_catalog stores each pattern index in its cache folder; a fresh
    catalog of the same cache reads it back (memory-mapped, not made again) with the
    same arrays; a corrupted file is found by its checksum and the index made again."""
    import logging
    import os
    from pathlib import Path

    from boresight.api import load_catalog
    from boresight.catalog.patterns import build_pattern_index

    # A tetra3-sized field (11.4° × 8.6°): a small index, made in a tenth of a second.
    parameters = (np.radians(3.4), 4, np.radians(8.5), np.radians(0.01))
    made = catalog.pattern_index(*parameters)
    folders = sorted(Path(catalog.info.cache_path).glob("patterns-*"))
    assert folders, "no pattern index stored beside the catalog"
    fresh = build_pattern_index(catalog.pairs, catalog.info.bright_stars, *parameters)

    def same(index):
        for name in ("keys", "stars", "sides", "pattern"):
            np.testing.assert_array_equal(getattr(index, name), getattr(fresh, name))
        assert (index.radius_rad, index.per_radius, index.max_side_rad, index.bin_rad) == (
            fresh.radius_rad, fresh.per_radius, fresh.max_side_rad, fresh.bin_rad)

    same(made)
    again = load_catalog()  # the same cache: the catalog is read, not built
    assert again.info.status == "loaded"
    with caplog.at_level(logging.INFO, logger="boresight.catalog.starcatalog"):
        read = again.pattern_index(*parameters)
    assert "pattern index read from" in caplog.text  # not made anew
    same(read)
    caplog.clear()
    # One file spoilt (replaced, as an editor would: the mapping above stays valid).
    (folder,) = [f for f in folders if (f / "keys.npy").exists()
                 and np.array_equal(np.load(f / "keys.npy"), fresh.keys)]
    spoilt = np.load(folder / "keys.npy").copy()
    spoilt[0] += 1
    np.save(folder / "spoilt.npy", spoilt)
    os.replace(folder / "spoilt.npy", folder / "keys.npy")
    with caplog.at_level(logging.INFO, logger="boresight.catalog.starcatalog"):
        remade = load_catalog().pattern_index(*parameters)
    assert "made again: corrupt: checksum of keys.npy differs" in caplog.text
    assert "read from" not in caplog.text
    same(remade)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="boresight.catalog.starcatalog"):
        same(load_catalog().pattern_index(*parameters))  # and stored again
    assert "pattern index read from" in caplog.text


def test_the_stored_pattern_indices_are_few_the_least_recently_used_removed(catalog,
                                                                           monkeypatch):
    """At most PATTERN_INDICES_STORED are kept in the catalog's folder: storing one more
    removes the one read or made longest ago, never one just read."""
    from pathlib import Path

    from boresight.api import load_catalog
    from boresight.catalog import starcatalog

    monkeypatch.setattr(starcatalog, "PATTERN_INDICES_STORED", 2)
    stored = Path(catalog.info.cache_path)
    for folder in stored.glob("patterns-*"):  # what other tests stored
        shutil.rmtree(folder)

    def folders():
        return {f.name for f in stored.glob("patterns-*")}

    sizes = [(np.radians(3.4), 4, np.radians(8.5), np.radians(b)) for b in (0.011, 0.012, 0.013)]
    load_catalog().pattern_index(*sizes[0])
    first = folders()
    load_catalog().pattern_index(*sizes[1])
    second = folders() - first
    assert len(first) == 1 and len(second) == 1
    time.sleep(0.05)
    load_catalog().pattern_index(*sizes[0])  # read again: now the last used
    load_catalog().pattern_index(*sizes[2])
    assert len(folders()) == 2 and first <= folders() and not second & folders()
