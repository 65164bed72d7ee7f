"""Writing telemetry tables to CSV or Parquet, whole or a block at a time, atomically.

:func:`write_table` writes a :class:`~boresight.telemetry.readers.Table` (or a mapping
of name to array) so that :func:`~boresight.telemetry.readers.read_table` gives it
back exactly: floats in Python's ``repr``, NaN as an empty field, a time column read
from date-times as its original text, and in Parquet the time column's name in the
metadata.  :class:`TableWriter` appends tables of the same columns to one file, for
results written block by block (:mod:`boresight.telemetry.stream`).  A file appears
whole or not at all.
"""

import csv
import math
from collections.abc import Mapping
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from boresight.errors import InputError
from boresight.fileio import atomic_path
from boresight.telemetry.readers import _TIME_METADATA, CSV_SUFFIXES, PARQUET_SUFFIXES
from boresight.telemetry.table import Table

__all__ = ["TableWriter", "arrow_table", "write_table"]


def write_table(table_or_columns, path) -> Path:
    """Write a table (or a mapping of name to 1-D array) to CSV or Parquet, atomically.

    The format follows the extension (``.csv``/``.txt`` or ``.parquet``); the file
    appears whole or not at all.  CSV gets a header row; floats are written in
    Python's ``repr`` (shortest text that round-trips, at most 17 significant
    digits), NaN as an empty field.  A time column read from date-times is
    written as its original text (:attr:`Table.time_text`), in Parquet too, so
    reading the file back gives the same table.  Parquet records the time
    column's name in its metadata.

    Returns
    -------
    pathlib.Path
        The path written.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "out.csv"
    >>> _ = write_table({"t": [0.0, 0.1], "x": [1.0, float("nan")]}, path)
    >>> print(path.read_text(), end="")
    t,x
    0.0,1.0
    0.1,
    """
    if isinstance(table_or_columns, Table):
        table = table_or_columns
    elif isinstance(table_or_columns, Mapping):
        table = Table({name: np.asarray(values) for name, values in table_or_columns.items()})
    else:
        raise InputError("write_table needs a Table or a mapping of column name to array, "
                         f"not {type(table_or_columns).__name__}")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in CSV_SUFFIXES + PARQUET_SUFFIXES:
        raise InputError(f"{path}: cannot write a table as {path.suffix or '(no extension)'!r}; "
                         "use .csv or .parquet")
    with atomic_path(path) as temporary:
        if suffix in CSV_SUFFIXES:
            _write_csv(table, temporary)
        else:
            _write_parquet(table, temporary)
    return path



def _cells(values: np.ndarray) -> list[str]:
    kind = values.dtype.kind
    if kind == "f":
        return ["" if math.isnan(v) else repr(v) for v in values.astype(np.float64).tolist()]
    if kind in "iu":
        return [str(v) for v in values.tolist()]
    if kind == "b":
        return ["true" if v else "false" for v in values.tolist()]
    if kind == "M":
        return ["" if missing else str(text) for text, missing
                in zip(np.datetime_as_string(values).tolist(), np.isnat(values).tolist(),
                       strict=True)]
    return ["" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)
            for v in values.tolist()]


def _write_csv(table: Table, temporary) -> None:
    with open(temporary, "w", newline="", encoding="utf-8") as file:
        write_csv_header(file, list(table.columns))
        write_csv_rows(file, table)


def write_csv_header(file, names) -> None:
    """The header line of a table's CSV (the first name quoted when it starts with
    '#', lest a reader take it for a comment)."""
    quoting = csv.QUOTE_ALL if names and names[0].startswith("#") else csv.QUOTE_MINIMAL
    csv.writer(file, lineterminator="\n", quoting=quoting).writerow(names)


def write_csv_rows(file, table: Table) -> None:
    """The rows of a table as CSV lines, as :func:`write_table` writes them."""
    cells = []
    for name, values in table.columns.items():
        if name == table.time_column and table.time_text is not None:
            cells.append(_cells(table.time_text))
        else:
            cells.append(_cells(values))
    csv.writer(file, lineterminator="\n").writerows(zip(*cells, strict=True))


def _write_parquet(table: Table, temporary) -> None:
    import pyarrow.parquet as pq

    pq.write_table(arrow_table(table), temporary)


def arrow_table(table: Table):
    """The pyarrow table :func:`write_table` writes to Parquet (the time column's name
    in its metadata)."""
    import pyarrow as pa

    arrays = {}
    for name, values in table.columns.items():
        if name == table.time_column and table.time_text is not None:
            arrays[name] = pa.array(table.time_text.tolist(), type=pa.string())
        elif values.dtype.kind == "O":
            try:
                arrays[name] = pa.array(values.tolist())
            except (pa.ArrowInvalid, pa.ArrowTypeError) as error:
                raise InputError(f"column {name!r} mixes kinds of values ({error}); give one "
                                 "kind per column") from error
        else:
            arrays[name] = pa.array(values)
    metadata = {}
    if table.time_column is not None:
        metadata[_TIME_METADATA] = table.time_column.encode()
    return pa.table(arrays).replace_schema_metadata(metadata)


class TableWriter:
    """Write tables of the same columns one after another to one CSV or Parquet file.

    The file is written beside its final path and renamed onto it by
    :meth:`close`; if the writer is left by an exception, nothing appears.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "out.csv"
    >>> with TableWriter(path) as writer:
    ...     writer.write(Table({"t": np.array([0.0]), "x": np.array([1.5])}))
    ...     writer.write(Table({"t": np.array([1.0]), "x": np.array([np.nan])}))
    >>> print(path.read_text(), end="")
    t,x
    0.0,1.5
    1.0,
    """

    def __init__(self, path):
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in CSV_SUFFIXES + PARQUET_SUFFIXES:
            raise InputError(f"{self.path}: cannot write a table as {suffix or '(none)'!r}; "
                             "use .csv or .parquet")
        self._csv = suffix in CSV_SUFFIXES
        self._stack = ExitStack()
        self._temporary = self._stack.enter_context(atomic_path(self.path))
        self._file = None
        self._parquet = None
        self._names = None

    def write(self, table: Table) -> None:
        """Append the rows of ``table`` (the same columns every time)."""
        names = list(table.columns)
        if self._names is None:
            self._names = names
        elif names != self._names:
            raise InputError(f"{self.path}: the columns changed from {self._names} to {names}")
        if self._csv:
            if self._file is None:
                self._file = self._stack.enter_context(
                    open(self._temporary, "w", newline="", encoding="utf-8"))
                write_csv_header(self._file, names)
            write_csv_rows(self._file, table)
            return
        import pyarrow.parquet as pq

        arrow = arrow_table(table)
        if self._parquet is None:
            self._schema = arrow.schema
            self._parquet = pq.ParquetWriter(self._temporary, self._schema)
            self._stack.callback(self._parquet.close)
        self._parquet.write_table(arrow.cast(self._schema))

    def close(self, ok: bool = True) -> None:
        """Finish the file: renamed onto its path when ``ok``, else removed."""
        if not ok:
            self._stack.__exit__(RuntimeError, RuntimeError("abandoned"), None)
            return
        if self._names is None and self._csv:
            open(self._temporary, "w").close()
        self._stack.close()

    def __enter__(self):
        return self

    def __exit__(self, kind, value, traceback):
        if kind is None:
            self.close()
        else:
            self._stack.__exit__(kind, value, traceback)
        return False
