"""The telemetry screen on a pandas DataFrame: the same figures as on arrays, tables on
the frame's own index, the frame itself untouched."""

import numpy as np
import pandas as pd
import pytest

from boresight.errors import InputError
from boresight.telemetry.checks import Check
from boresight.telemetry.dataframe import screen_frame
from boresight.telemetry.functions import quaternion_norm
from boresight.telemetry.screen import screen_columns
from tests.test_telemetry_screen import QUATERNION, _columns, _slew


@pytest.fixture
def corrupted():
    t, q, _ = _slew(5000, seed=8)
    rows = np.array([100, 1234, 4000])
    q = q.copy()
    q[rows, 2] = 0.0
    frame = pd.DataFrame(_columns(q=q), index=pd.RangeIndex(10_000, 15_000, name="packet"))
    frame.insert(0, "time", t)
    return frame, rows


def test_a_dataframe_is_screened_as_its_arrays_are(corrupted):
    frame, rows = corrupted
    before = frame.copy(deep=True)
    check = Check("attitude", "quaternion_norm", tuple(QUATERNION), restore=True)
    out = screen_frame(frame, [check], time_column="time")
    plain = screen_columns({c: frame[c].to_numpy() for c in frame.columns}, [check],
                           time=frame["time"].to_numpy())
    pd.testing.assert_frame_equal(frame, before)  # the input is not touched
    assert out.flags.index.equals(frame.index) and out.clean.index.equals(frame.index)
    assert np.array_equal(out.flags["attitude"].to_numpy(), plain.results[0].flags)
    assert np.flatnonzero(out.flags["rejected"].to_numpy()).tolist() == rows.tolist()
    for name in frame.columns:
        np.testing.assert_array_equal(out.clean[name].to_numpy(), plain.clean[name])
    # Each lost component is restored from the norm, on its own row and index label.
    assert sorted(out.restored["row"]) == rows.tolist()
    assert set(out.restored["column"]) == {"q2"}
    assert out.restored["index"].tolist() == (10_000 + out.restored["row"]).tolist()
    q = frame[QUATERNION].to_numpy()
    new = out.clean[QUATERNION].to_numpy()[rows]
    assert np.abs(np.linalg.norm(new, axis=1) - 1.0).max() < 1e-5
    assert out.summary()["checks"]["attitude"]["flagged"] == 3
    assert np.array_equal(new[:, [0, 1, 3]], q[rows][:, [0, 1, 3]])


def test_the_functions_take_dataframe_columns(corrupted):
    frame, rows = corrupted
    y = quaternion_norm(frame[QUATERNION])
    assert y.shape == (len(frame),)
    assert np.flatnonzero(np.abs(y - 1.0) > 1e-3).tolist() == rows.tolist()


def test_bad_frames_are_refused_with_what_to_fix(corrupted):
    frame, _ = corrupted
    check = Check("attitude", "quaternion_norm", tuple(QUATERNION))
    with pytest.raises(InputError, match="time column 'clock'"):
        screen_frame(frame, [check], time_column="clock")
    with pytest.raises(InputError, match="screen_columns"):
        screen_frame(frame.to_dict("list"), [check])
    with pytest.raises(InputError, match="not among|no column|q9"):
        screen_frame(frame, [Check("a", "quaternion_norm", ("q0", "q1", "q2", "q9"))])
