"""Columns as a screening leaves them: the input's arrays with the values the checks
invalidated (NaN) and restored laid over them, each column made only when it is read.

A screening changes a few samples of its argument columns; copying every such column
whole costs more than the screening itself (a copy of 10⁷ samples is a pass of
reading and one of writing).  :class:`ScreenedColumns` keeps the input arrays and the
changes, and makes a column — a new float64 array, the input never written to — the
first time it is read; a column nothing changed is a read-only view of the input.
Likewise :class:`ColumnStack` reads a check's argument columns as the rows of one
array without stacking them, and :class:`RowMasks` keeps a check's invalidated rows
as indices, making a mask only when one is read.
"""

from collections.abc import ItemsView, Iterator, Mapping, ValuesView

import numpy as np


class _Unmade:
    """What a changed column holds until it is read (never handed out)."""

    def __repr__(self) -> str:
        return "<column made when read>"


_UNMADE = _Unmade()


class ScreenedColumns(dict):
    """Column name → 1-D array: the input's columns with the changes laid over them.

    A dict (``pandas.DataFrame(columns)``, ``dict(columns)`` and ``{**columns}`` see
    every column as it is read).  Each changed column is made once, on first read,
    as a new float64 array; an unchanged one is a read-only view of the input's
    array.

    Parameters
    ----------
    base : dict
        Column name → array; kept, never modified.
    """

    def __init__(self, base: dict):
        super().__init__((name, read_only(values)) for name, values in base.items())
        self._base = dict(base)
        self._changes: dict[str, list] = {}

    def __getitem__(self, name: str) -> np.ndarray:
        value = dict.__getitem__(self, name)
        if value is _UNMADE:
            value = np.array(self._base[name], dtype=np.float64, copy=True)
            for rows, new in self._changes[name]:
                value[rows] = new
            dict.__setitem__(self, name, value)
        return value

    def __iter__(self) -> Iterator[str]:
        # Not dict's own iterator: dict(), {**…} and update() then read each column
        # through __getitem__, which makes it, instead of the storage.
        return iter(list(dict.keys(self)))

    def get(self, name, default=None):
        return self[name] if name in self else default

    def items(self):
        return ItemsView(self)

    def values(self):
        return ValuesView(self)

    def __repr__(self) -> str:
        changed = [name for name in dict.keys(self) if self.is_changed(name)]
        return f"ScreenedColumns({list(dict.keys(self))}, changed={changed})"

    def is_changed(self, name: str) -> bool:
        """Whether any value of column ``name`` was invalidated or restored."""
        return bool(self._changes.get(name))

    def change(self, name: str, rows: np.ndarray, values) -> None:
        """Set column ``name`` at the sorted, distinct ``rows`` to ``values`` (an array
        of their length, or one value for all) in what this mapping gives."""
        rows = np.asarray(rows, dtype=np.intp)
        if not len(rows):
            return
        values = np.asarray(values, dtype=np.float64)
        current = dict.__getitem__(self, name)
        made = current is not _UNMADE and self.is_changed(name)
        self._changes.setdefault(name, []).append((rows, values))
        if made:
            current[rows] = values
        else:
            dict.__setitem__(self, name, _UNMADE)

    def at(self, name: str, rows: np.ndarray) -> np.ndarray:
        """Column ``name``'s values at ``rows`` (sorted, distinct), as it is now, without
        making the column."""
        rows = np.asarray(rows, dtype=np.intp)
        current = dict.__getitem__(self, name)
        if current is not _UNMADE:
            return np.asarray(current, dtype=np.float64)[rows]
        out = np.asarray(self._base[name], dtype=np.float64)[rows]
        for changed, new in self._changes.get(name, ()):
            where = np.minimum(np.searchsorted(changed, rows), len(changed) - 1)
            hit = changed[where] == rows
            out[hit] = np.broadcast_to(new, changed.shape)[where[hit]]
        return out

    def sliced(self, rows: slice) -> "ScreenedColumns":
        """Rows ``rows.start`` to ``rows.stop`` (a slice of step 1) of every column, with
        their changes; nothing is made."""
        start, stop, step = rows.indices(len(next(iter(self._base.values()), ())))
        if step != 1:
            raise ValueError(f"sliced({rows!r}): a slice of step 1 only")
        part = ScreenedColumns({name: values[start:stop] for name, values in self._base.items()})
        for name, changes in self._changes.items():
            for changed, new in changes:
                inside = (changed >= start) & (changed < stop)
                if inside.any():
                    part.change(name, changed[inside] - start,
                                new if new.ndim == 0 else new[inside])
        return part

    def snapshot(self, names) -> "ScreenedColumns":
        """The columns ``names`` as they are now; changes made here later do not reach it."""
        copy = ScreenedColumns({name: self._base[name] for name in names})
        for name in names:
            for rows, new in self._changes.get(name, ()):
                copy.change(name, rows, new)
        return copy


def read_only(values) -> np.ndarray:
    """A view of ``values`` that cannot be written through."""
    view = np.asarray(values).view()
    view.flags.writeable = False
    return view


class ColumnStack:
    """Equal-length 1-D columns read as the rows of an ``(N, k)`` array, never stacked
    whole: the arguments of a check where only some rows are looked at.

    ``stack[rows]`` (an index array, or a slice) gathers those rows as a new
    ``(len, k)`` array; ``stack[:, j]`` is column j, read-only.  ``np.asarray(stack)``
    stacks every row (what the indexing spares).

    Parameters
    ----------
    columns : sequence of numpy.ndarray
        float64, one length.
    """

    ndim = 2

    def __init__(self, columns):
        self.columns = tuple(np.asarray(c, dtype=np.float64) for c in columns)
        lengths = {len(c) for c in self.columns}
        if len(lengths) != 1:
            raise ValueError(f"columns of different lengths {sorted(lengths)}")
        self.shape = (lengths.pop(), len(self.columns))

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key) -> np.ndarray:
        if isinstance(key, tuple):
            rows, column = key
            if rows == slice(None) and isinstance(column, int | np.integer):
                return read_only(self.columns[column])
            raise TypeError(f"ColumnStack[{key!r}]: only [:, j] of the tuple indices")
        if isinstance(key, slice):
            return np.column_stack([c[key] for c in self.columns])
        index = np.asarray(key)
        if index.dtype == bool:
            index = np.flatnonzero(index)
        out = np.empty((self.shape[1], len(index)))  # each column gathered contiguously
        for j, column in enumerate(self.columns):
            np.take(column, index, out=out[j])
        return out.T

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        return np.column_stack(self.columns).astype(dtype or np.float64, copy=False)


def rows_of(samples, index) -> np.ndarray:
    """Rows ``index`` of an ``(N, k)`` array or a :class:`ColumnStack`, as an array."""
    return samples[index] if isinstance(samples, ColumnStack) else np.asarray(samples)[index]


class RowMasks(Mapping):
    """Name → bool ``(N,)`` mask of some rows, kept as the sorted row indices and made
    into a mask only when read (a mask of 10⁷ rows per argument costs a pass).

    ``rows(name)`` gives the indices and ``count(name)`` their number without making
    the mask.
    """

    def __init__(self, length: int):
        self._length = int(length)
        self._rows: dict[str, np.ndarray] = {}
        self._made: dict[str, np.ndarray] = {}

    def set(self, name: str, rows: np.ndarray) -> None:
        """Mark the sorted, distinct ``rows`` for ``name``."""
        self._rows[name] = np.asarray(rows, dtype=np.intp)
        self._made.pop(name, None)

    def rows(self, name: str) -> np.ndarray:
        """The sorted row indices of ``name``."""
        return self._rows[name]

    def count(self, name: str, start: int = 0, stop: int | None = None) -> int:
        """How many of ``name``'s rows lie in ``start`` to ``stop`` (all by default)."""
        rows = self._rows[name]
        if start == 0 and stop is None:
            return len(rows)
        stop = self._length if stop is None else stop
        return int(np.searchsorted(rows, stop) - np.searchsorted(rows, start))

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._made:
            mask = np.zeros(self._length, dtype=bool)
            mask[self._rows[name]] = True
            self._made[name] = mask
        return self._made[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._rows)

    def __len__(self) -> int:
        return len(self._rows)
