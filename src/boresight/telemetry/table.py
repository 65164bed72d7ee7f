"""The one in-memory form of telemetry: named 1-D columns and the time column.

Every reader (:mod:`.readers`, :mod:`.flightlogs`, :mod:`.blockio`) gives a
:class:`Table` and every writer (:mod:`.writers`) takes one; the screening itself
works on its columns.
"""

import difflib
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from boresight.errors import InputError
from boresight.telemetry.columns import read_only

__all__ = ["Table"]

_MAX_LISTED = 60


@dataclass(frozen=True, eq=False)
class Table:
    """Named 1-D columns of equal length, in the input's order, and the time column.

    Parameters
    ----------
    columns : dict of str to numpy.ndarray
        Name to 1-D array; all of the same length.  The arrays are stored as
        read-only views: copy one before changing it.  Numbers keep their
        dtype (``float32`` from a ULog stays ``float32``); text is an object array
        of ``str``, an empty field being ``""``.
    time_column : str or None
        The name of the time column, which holds float64 seconds, or None.
    source : str
        The path the table was read from (or ``"<memory>"``).
    time_text : numpy.ndarray or None
        The time column's original text (object array of ``str``) when the input
        gave date-times, so that outputs can echo it; None otherwise.

    Examples
    --------
    >>> table = Table({"t": np.array([0.0, 1.0]), "mode": np.array(["A", "B"], dtype=object)},
    ...               time_column="t")
    >>> len(table), table.time
    (2, array([0., 1.]))
    >>> table.numeric("mode")
    Traceback (most recent call last):
    ...
    boresight.errors.InputError: <memory>: column 'mode' holds text (first value 'A'), \
not numbers; name a numeric column
    """

    columns: dict[str, np.ndarray]
    time_column: str | None = None
    source: str = "<memory>"
    time_text: np.ndarray | None = None

    def __post_init__(self):
        if not isinstance(self.columns, Mapping):
            raise InputError(f"{self.source}: columns must be a mapping of name to array, "
                             f"not {type(self.columns).__name__}")
        columns: dict[str, np.ndarray] = {}
        length = None
        for name, values in self.columns.items():
            if not isinstance(name, str):
                raise InputError(f"{self.source}: column names must be str, not {name!r}")
            array = np.asarray(values)
            if array.ndim != 1:
                raise InputError(f"{self.source}: column {name!r} has shape {array.shape}; "
                                 "every column must be 1-D (split arrays into name[0], ...)")
            if length is None:
                length = len(array)
            elif len(array) != length:
                raise InputError(f"{self.source}: column {name!r} has {len(array)} values but "
                                 f"the columns before it have {length}; give equal lengths")
            columns[name] = read_only(array)
        object.__setattr__(self, "columns", columns)
        if self.time_column is not None:
            if self.time_column not in columns:
                raise InputError(_missing_column(self.time_column, columns, self.source,
                                                 what="time column"))
            if columns[self.time_column].dtype.kind not in "iuf":
                raise InputError(f"{self.source}: time column {self.time_column!r} must hold "
                                 "numbers (seconds)")
        if self.time_text is not None:
            if self.time_column is None:
                raise InputError(f"{self.source}: time_text given without a time_column")
            text = np.asarray(self.time_text, dtype=object)
            if text.shape != (length or 0,):
                raise InputError(f"{self.source}: time_text has shape {text.shape}; it needs "
                                 f"one entry per row ({length or 0})")
            object.__setattr__(self, "time_text", read_only(text))

    def __len__(self) -> int:
        """The number of rows."""
        for values in self.columns.values():
            return len(values)
        return 0

    def __repr__(self) -> str:
        return (f"Table({len(self)} rows, {len(self.columns)} columns, "
                f"time_column={self.time_column!r}, source={self.source!r})")

    @property
    def names(self) -> tuple[str, ...]:
        """The column names, in the input's order."""
        return tuple(self.columns)

    @property
    def time(self) -> np.ndarray | None:
        """The time column as float64 seconds, or None when there is none."""
        return None if self.time_column is None else self.numeric(self.time_column)

    def column(self, name: str) -> np.ndarray:
        """The column ``name`` as stored (read-only).

        Raises
        ------
        InputError
            When there is no such column; the message lists the columns there are.
        """
        try:
            return self.columns[name]
        except KeyError:
            raise InputError(_missing_column(name, self.columns, self.source)) from None

    def numeric(self, name: str) -> np.ndarray:
        """The column ``name`` as float64 (read-only; a view when already float64).

        Integers and booleans convert; NaN marks a missing value.

        Raises
        ------
        InputError
            When there is no such column, or it holds text or date-times.
        """
        values = self.column(name)
        if values.dtype == np.float64:
            return values
        if values.dtype.kind in "iufb":
            return read_only(values.astype(np.float64))
        if values.dtype.kind == "O":
            first = next((v for v in values if v is not None and v != ""), None)
            what = f"text (first value {first!r})" if first is not None else "only empty text"
        else:
            what = f"values of type {values.dtype}"
        raise InputError(f"{self.source}: column {name!r} holds {what}, not numbers; "
                         "name a numeric column")


def _missing_column(name, columns, source, what="column") -> str:
    names = list(columns)
    close = difflib.get_close_matches(str(name), names, n=3)
    hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
    listed = ", ".join(map(repr, names[:_MAX_LISTED]))
    if len(names) > _MAX_LISTED:
        listed += f", ... and {len(names) - _MAX_LISTED} more"
    return (f"{source}: no {what} {name!r}{hint}; the columns are: {listed or '(none)'}; "
            "names must match the file exactly")
