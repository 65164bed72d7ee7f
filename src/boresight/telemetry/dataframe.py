"""Screening a pandas DataFrame: :func:`screen_columns` with tables in and out.

The characteristic functions of :mod:`.functions` take any array-like, a
DataFrame's columns among them (``quaternion_norm(df[["q0", "q1", "q2", "q3"]])``).
This module is the screen itself for a DataFrame: its columns are screened as
arrays (the frame is not modified) and the results come back as DataFrames on
the frame's own index, so they line up with the input row for row.  pandas is
imported only here, when a DataFrame is given; it is not a dependency of
Boresight (``pip install pandas``).
"""

from dataclasses import dataclass

import numpy as np

from boresight.errors import InputError
from boresight.telemetry.checks import Check
from boresight.telemetry.screen import ScreenResult, screen_columns


@dataclass
class FrameScreenResult:
    """:class:`~boresight.telemetry.screen.ScreenResult` of a DataFrame, with tables.

    Attributes
    ----------
    result : ScreenResult
        Every figure of the screening (per check: y, flags, tolerance, attribution).
    flags : pandas.DataFrame
        On the input's index: one bool column per check name and ``rejected``.
    clean : pandas.DataFrame
        The input's columns, invalidated values NaN and restored values filled.
    restored : pandas.DataFrame
        One row per restored value: ``index`` (the input's index label), ``row`` (its
        position), ``column``, ``old``, ``new``, ``method``.
    """

    result: ScreenResult
    flags: object
    clean: object
    restored: object

    def summary(self) -> dict:
        """The summary of :meth:`ScreenResult.summary` (what ``summary.json`` holds)."""
        return self.result.summary()


def screen_frame(frame, checks: list[Check], time_column: str | None = None
                 ) -> FrameScreenResult:
    """Screen the columns of a pandas DataFrame with ``checks``.

    Parameters
    ----------
    frame : pandas.DataFrame
        One column per parameter; not modified.
    checks : list of Check
        As for :func:`~boresight.telemetry.screen.screen_columns`.
    time_column : str, optional
        The column of sample times (for interpolation and continuity); the row
        position when not given.

    Returns
    -------
    FrameScreenResult

    Examples
    --------
    >>> import pandas as pd
    >>> q = pd.DataFrame({"q0": [1.0, 1.0, 0.5, 1.0], "q1": 0.0, "q2": 0.0, "q3": 0.0})
    >>> out = screen_frame(q, [Check("q", "quaternion_norm", ("q0", "q1", "q2", "q3"),
    ...                               tolerance=1e-3)])
    >>> out.flags["q"].tolist()
    [False, False, True, False]
    >>> bool(out.clean["q0"].isna()[2])
    True
    """
    pandas = _pandas()
    if not isinstance(frame, pandas.DataFrame):
        raise InputError(f"screen_frame needs a pandas DataFrame, not {type(frame).__name__}; "
                         f"for a dict of arrays use screen_columns")
    names = [str(name) for name in frame.columns]
    if len(set(names)) != len(names):
        raise InputError(f"the DataFrame has repeated column names: {names}")
    columns = {str(name): frame[name].to_numpy() for name in frame.columns}
    time = None
    if time_column is not None:
        if time_column not in columns:
            raise InputError(f"time column {time_column!r} is not among the DataFrame's "
                             f"columns {names}")
        time = np.asarray(columns[time_column], dtype=np.float64)
    result = screen_columns(columns, checks, time=time)
    index = frame.index
    flags = pandas.DataFrame({r.check.name: r.flags for r in result.results}, index=index)
    flags["rejected"] = result.rejected
    clean = pandas.DataFrame({name: result.clean[name] for name in names}, index=index)
    clean.columns = frame.columns
    restored = pandas.DataFrame(
        [(index[row], row, column, old, new, method)
         for row, column, old, new, method in result.restored],
        columns=["index", "row", "column", "old", "new", "method"])
    return FrameScreenResult(result, flags, clean, restored)


def _pandas():
    try:
        import pandas
    except ImportError:  # pragma: no cover - depends on the environment
        raise InputError("screen_frame needs pandas (pip install pandas); "
                         "screen_columns takes a dict of numpy arrays without it") from None
    return pandas
