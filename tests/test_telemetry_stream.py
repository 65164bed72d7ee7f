"""Screening in blocks (bounded memory) against screening the whole series at once: the
same flags, invalidations, restored values and records, faults on the block edges
included; and the first block's scales against the whole series' own."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from boresight.errors import InputError
from boresight.telemetry.checks import Check
from boresight.telemetry.screen import screen_columns
from boresight.telemetry.stream import StreamScreen, screen_stream

NOISE = 1e-6
QUATERNION = ("q0", "q1", "q2", "q3")
DCM = tuple(f"m{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
BLOCK = 1000


def _telemetry(n, seed):
    """A spinning attitude as quaternions and DCMs with noise, a rate-like parameter and a
    slowly drifting temperature, with faults of every kind, many on block edges."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=np.float64) * 0.1
    angles = np.column_stack([0.05 * t, 0.3 * np.sin(t / 50), 0.2 * np.cos(t / 70)])
    rotation = Rotation.from_euler("zyx", angles)  # a steady spin with a wobble
    q = rotation.as_quat() + rng.normal(scale=NOISE, size=(n, 4))
    m = rotation.as_matrix().reshape(n, 9) + rng.normal(scale=NOISE, size=(n, 9))
    rate = np.sin(t / 3.0) + rng.normal(scale=1e-3, size=n)
    temperature = 20 + 0.01 * t + rng.normal(scale=0.05, size=n)
    edges = np.concatenate([np.arange(BLOCK, n, BLOCK)[:, None] + [-2, -1, 0, 1]]).ravel()
    rows = np.unique(np.concatenate([edges, rng.choice(n, 300, replace=False)]))
    rows = rows[(rows > 3) & (rows < n - 3)]
    kind = rng.integers(0, 5, len(rows))
    k = rng.integers(0, 4, len(rows))
    j = rng.integers(0, 9, len(rows))
    q[rows[kind == 0], k[kind == 0]] += 0.05  # spikes
    q[rows[kind == 1], k[kind == 1]] *= -1.0  # sign flips
    m[rows[kind == 2], j[kind == 2]] += 0.02
    m[rows[kind == 3]] = 0.0  # zeroed records
    rate[rows[kind == 4]] += 0.5
    temperature[rows[kind == 4]] -= 3.0
    q[n // 3: n // 3 + 7] = np.nan  # a dropout (shorter than the margin)
    columns = {f"q{c}": q[:, c] for c in range(4)}
    columns.update({name: m[:, c] for c, name in enumerate(DCM)})
    columns.update(rate=rate, temperature=temperature)
    return t, columns


CHECKS = [
    Check("norm", "quaternion_norm", QUATERNION, restore=True),
    Check("continuity", "quaternion_continuity", QUATERNION, restore=True),
    Check("cofactor", "dcm_cofactor", DCM, restore=True),
    Check("total", "dcm_total", DCM),
    Check("total-local", "dcm_total", DCM, filter="local"),
    Check("rate", "expression", ("rate",), expression="rate", filter="fast", restore=True),
    Check("rate-smooth", "expression", ("rate",), expression="rate", filter="smooth"),
    Check("temperature", "expression", ("temperature",), expression="temperature",
          filter="slow", restore=True),
]


def _in_blocks(columns, time, piece_rows, **settings):
    stream = StreamScreen(CHECKS, block_rows=BLOCK, **settings)
    blocks = []
    n = len(time)
    for start in range(0, n, piece_rows):
        piece = {name: values[start:start + piece_rows] for name, values in columns.items()}
        blocks += stream.feed(piece, time[start:start + piece_rows])
    blocks += stream.close()
    return stream, blocks


def _records(restored):
    """The restored records in one order (the blocks give them block by block, the whole
    series check by check), NaN made comparable."""
    plain = [tuple(None if isinstance(v, float) and np.isnan(v) else v for v in record)
             for record in restored]
    return sorted(plain, key=lambda record: (record[0], record[1], record[4]))


@pytest.mark.parametrize("piece_rows", [337, 1000, 25_000])
def test_blocks_give_what_the_whole_series_gives_with_the_same_scales(piece_rows):
    t, columns = _telemetry(10_000, seed=3)
    original = {name: values.copy() for name, values in columns.items()}
    stream, blocks = _in_blocks(columns, t, piece_rows)
    whole = screen_columns(columns, CHECKS, time=t, scales=stream.scales)
    assert [b.start for b in blocks] == list(range(0, 10_000, BLOCK))
    for r in whole.results:
        name = r.check.name
        got = np.concatenate([b.flags[name] for b in blocks])
        assert np.array_equal(got, r.flags), name
        assert r.flags.sum() > 0, name  # every check has something to find
    assert np.array_equal(np.concatenate([b.rejected for b in blocks]), whole.rejected)
    for name, values in whole.clean.items():
        np.testing.assert_array_equal(np.concatenate([b.clean[name] for b in blocks]), values,
                                      err_msg=name)
    assert _records([b for block in blocks for b in block.restored]) == _records(whole.restored)
    assert len(whole.restored) > 500
    summary, expected = stream.summary(), whole.summary()
    assert summary["rejected"] == expected["rejected"]
    for name, check in expected["checks"].items():
        for key in ("samples", "flagged", "filter", "attributed", "invalidated"):
            assert summary["checks"][name][key] == check[key], (name, key)
    assert summary["restored"] == expected["restored"]
    for name, values in columns.items():  # the input is read-only
        np.testing.assert_array_equal(values, original[name])


def test_the_first_block_measures_the_scales_the_whole_series_has():
    """Calibrated on its first 5,000 rows, a stationary 50,000-row series gets windows
    within 10 % of those measured on all of it, and nearly the same flags."""
    t, columns = _telemetry(50_000, seed=4)
    stream = StreamScreen(CHECKS, block_rows=5_000)
    blocks = [*stream.feed(columns, t), *stream.close()]
    whole = screen_columns(columns, CHECKS, time=t)
    for k, r in enumerate(whole.results):
        for key, value in r.scales.items():
            # A trend (the median step) near 0 is compared in units of the threshold.
            atol = 0.1 * float(np.max(r.scales["threshold"])) if key == "trend" else 0.0
            np.testing.assert_allclose(stream.scales[k][key], value, rtol=0.1, atol=atol,
                                       err_msg=f"{r.check.name} {key}")
    rejected = np.concatenate([b.rejected for b in blocks])
    assert np.sum(rejected != whole.rejected) <= 0.001 * len(rejected)


def test_screen_stream_takes_pieces_and_refuses_what_it_cannot_use():
    t, columns = _telemetry(3_000, seed=5)
    pieces = [({n: v[s:s + 700] for n, v in columns.items()}, t[s:s + 700])
              for s in range(0, 3_000, 700)]
    blocks = list(screen_stream(pieces, CHECKS, block_rows=BLOCK))
    assert sum(len(b.rejected) for b in blocks) == 3_000
    stream = StreamScreen(CHECKS)
    list(stream.feed(columns, t))
    with pytest.raises(InputError, match="same columns"):
        list(stream.feed({"q0": t}, t))
    with pytest.raises(InputError, match="time with every piece"):
        list(stream.feed(columns))
    with pytest.raises(InputError, match="time has shape \\(10,\\) for a piece of 3000 rows"):
        list(stream.feed(columns, t[:10]))
    with pytest.raises(InputError, match="block_rows"):
        StreamScreen(CHECKS, block_rows=0)
    with pytest.raises(InputError, match="no checks"):
        StreamScreen([])
