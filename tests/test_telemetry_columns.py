"""The screened columns (made when first read) and the unstacked argument columns,
against plain copies and stacks of the same arrays."""

import numpy as np
import pytest

from boresight.telemetry.checks import Check
from boresight.telemetry.columns import ColumnStack, ScreenedColumns
from boresight.telemetry.screen import screen_columns


def test_screened_columns_lay_changes_over_the_input_without_writing_it():
    base = {"a": np.arange(10.0), "b": np.arange(10, 20), "c": np.ones(10)}
    kept = {name: values.copy() for name, values in base.items()}
    columns = ScreenedColumns(base)
    columns.change("a", np.array([2, 5]), np.nan)
    columns.change("b", np.array([0, 9]), np.array([-1.0, -2.0]))
    columns.change("a", np.array([5, 7]), np.array([50.0, 70.0]))  # a later change wins
    expected_a = np.arange(10.0)
    expected_a[[2, 5, 7]] = [np.nan, 50.0, 70.0]
    np.testing.assert_array_equal(columns.at("a", np.array([1, 2, 5, 7])),
                                  expected_a[[1, 2, 5, 7]])  # before the column is made
    np.testing.assert_array_equal(columns["a"], expected_a)
    assert columns["b"].dtype == np.float64 and columns["b"][[0, 9]].tolist() == [-1.0, -2.0]
    assert columns.is_changed("a") and not columns.is_changed("c")
    assert not columns["c"].flags.writeable and np.shares_memory(columns["c"], base["c"])
    assert set(columns) == {"a", "b", "c"} and len(columns) == 3
    assert {**columns}.keys() == base.keys()
    for name, values in kept.items():
        np.testing.assert_array_equal(base[name], values)


def test_a_snapshot_keeps_the_columns_as_they_were():
    columns = ScreenedColumns({"a": np.zeros(5)})
    columns.change("a", np.array([1]), 1.0)
    then = columns.snapshot(["a"])
    columns["a"]  # made, then changed in place
    columns.change("a", np.array([2]), 2.0)
    assert then["a"].tolist() == [0, 1, 0, 0, 0]
    assert columns["a"].tolist() == [0, 1, 2, 0, 0]
    assert columns.at("a", np.array([1, 2])).tolist() == [1.0, 2.0]


def test_column_stack_reads_as_the_stacked_array():
    rng = np.random.default_rng(2)
    columns = [rng.normal(size=50) for _ in range(4)]
    stacked = np.column_stack(columns)
    stack = ColumnStack(columns)
    rows = np.array([0, 3, 3, 49])
    np.testing.assert_array_equal(stack[rows], stacked[rows])
    np.testing.assert_array_equal(stack[stacked[:, 0] > 0], stacked[stacked[:, 0] > 0])
    np.testing.assert_array_equal(stack[5:9], stacked[5:9])
    np.testing.assert_array_equal(stack[:, 2], columns[2])
    assert not stack[:, 2].flags.writeable
    np.testing.assert_array_equal(np.asarray(stack), stacked)
    assert stack.shape == (50, 4) and len(stack) == 50
    with pytest.raises(ValueError, match="different lengths"):
        ColumnStack([np.zeros(3), np.zeros(4)])


@pytest.mark.parametrize("function,restore", [("quaternion_norm", False),
                                               ("quaternion_norm", True),
                                               ("dcm_total", True)])
def test_unstacked_screening_equals_the_stacked_one(function, restore):
    """The same check through the unstacked path (float64 columns) and the stacked one
    (float32 columns, converted as they are stacked, of the same values): the same
    flags, culprits and restored values to the bit."""
    rng = np.random.default_rng(8)
    n = 3000
    q = np.cumsum(rng.normal(0, 0.002, (n, 4)), axis=0) + [0.5, 0.5, 0.5, 0.5]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    if function == "dcm_total":
        w, x, y, z = q.T
        values = np.column_stack([
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])
    else:
        values = q
    bad = rng.choice(np.arange(20, n - 20), 30, replace=False)
    values[bad, rng.integers(0, values.shape[1], 30)] += 0.05
    values[bad[:3], 1] = np.nan
    values = values.astype(np.float32).astype(np.float64)  # float32 holds them exactly
    names = [f"c{k}" for k in range(values.shape[1])]
    check = [Check("x", function, names, restore=restore)]
    unstacked = screen_columns({c: values[:, k] for k, c in enumerate(names)}, check)
    stacked = screen_columns({c: values[:, k].astype(np.float32) for k, c in enumerate(names)},
                             check)
    a, b = unstacked.results[0], stacked.results[0]
    np.testing.assert_array_equal(a.flags, b.flags)
    np.testing.assert_array_equal(a.culprit, b.culprit)
    assert a.flags[bad].all() and a.flags.sum() == len(bad)
    for name in names:
        np.testing.assert_array_equal(unstacked.clean[name], stacked.clean[name])
    assert bool(unstacked.restored) == restore
    assert repr(unstacked.restored) == repr(stacked.restored)  # NaN equal too


def test_a_slice_carries_the_changes_inside_it():
    columns = ScreenedColumns({"a": np.arange(10.0), "b": np.arange(10.0)})
    columns.change("a", np.array([1, 4, 8]), np.array([-1.0, -4.0, -8.0]))
    columns.change("b", np.array([2, 5]), np.nan)
    part = columns.sliced(slice(3, 9))
    np.testing.assert_array_equal(part["a"], columns["a"][3:9])
    np.testing.assert_array_equal(part["b"], columns["b"][3:9])
    assert part.is_changed("a") and not columns.sliced(slice(6, 8)).is_changed("b")
    with pytest.raises(ValueError, match="step 1"):
        columns.sliced(slice(0, 9, 2))


def test_screened_columns_are_a_dict_that_pandas_reads_column_by_column():
    pandas = pytest.importorskip("pandas")
    columns = ScreenedColumns({"a": np.arange(4.0), "b": np.ones(4)})
    columns.change("a", np.array([1]), np.nan)
    assert isinstance(columns, dict)
    frame = pandas.DataFrame(columns)
    assert list(frame.columns) == ["a", "b"] and np.isnan(frame["a"][1])
    assert dict(columns)["a"][1] != dict(columns)["a"][1]  # NaN, made, not the marker
    assert [np.isnan(v).sum() for v in columns.values()] == [1, 0]
    assert columns.get("a") is columns["a"] and columns.get("z") is None
