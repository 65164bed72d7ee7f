"""Telemetry tables read and written a block of rows at a time (bounded memory).

:func:`iter_tables` reads CSV and Parquet files in pieces of about ``rows``
rows, each a :class:`~boresight.telemetry.readers.Table` exactly as
:func:`~boresight.telemetry.readers.read_table` would give those rows (PX4 ULog
logs and CCSDS packet files are read whole: their libraries load them whole).
:class:`TableWriter` writes pieces one after the other to CSV or Parquet, the
file appearing whole, or not at all, when it is closed.
"""

from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

from boresight.errors import InputError
from boresight.fileio import atomic_path
from boresight.telemetry.readers import (
    CSV_SUFFIXES,
    PARQUET_SUFFIXES,
    Table,
    _check_readable,
    _csv_error,
    _csv_options,
    _csv_table,
    _no_rows,
    _parquet_table,
    arrow_table,
    read_table,
    write_csv_header,
    write_csv_rows,
)

__all__ = ["TableWriter", "iter_tables"]

_BYTES_PER_ROW_GUESS = 64


def iter_tables(path, *, rows: int = 262_144, time_column: str | None = None,
                **settings) -> Iterator[Table]:
    """Yield the rows of a telemetry file in pieces of about ``rows`` rows, in order.

    Parameters
    ----------
    path : str or os.PathLike
        As for :func:`~boresight.telemetry.readers.read_table`.
    rows : int
        Rows per piece (CSV pieces follow the reader's byte blocks, so their sizes
        vary about this).
    time_column : str, optional
        As for :func:`~boresight.telemetry.readers.read_table`; the first piece
        decides whether the file has one, and every piece must agree.
    **settings
        ``packet_definition``, ``topics``: for the formats read whole.

    Raises
    ------
    InputError
        As :func:`~boresight.telemetry.readers.read_table`; also when a CSV column
        changes type after the first piece (say, integers then a decimal), which
        a file read whole takes in its stride: read that file whole.
    """
    path = Path(path)
    _check_readable(path)
    suffix = path.suffix.lower()
    if suffix in CSV_SUFFIXES and not settings:
        pieces = _csv_pieces(path, time_column, rows)
    elif suffix in PARQUET_SUFFIXES and not settings:
        pieces = _parquet_pieces(path, time_column, rows)
    else:
        pieces = iter([read_table(path, time_column=time_column, **settings)])
    first = None
    for piece in pieces:
        if first is None:
            first = piece
        elif piece.time_column != first.time_column or list(piece.columns) != list(
                first.columns):
            raise InputError(f"{path}: the time column or the columns change after the first "
                             f"{len(first)} rows; read the file whole (no --block-rows)")
        yield piece
    if first is None:
        raise _no_rows(path)


def _csv_pieces(path: Path, time_column, rows: int) -> Iterator[Table]:
    import pyarrow as pa
    import pyarrow.csv as pcsv

    offset, names, candidate, parse_options = _csv_options(path, time_column)
    as_text = {candidate: pa.string()}
    block_size = max(1 << 20, rows * _BYTES_PER_ROW_GUESS)
    with open(path, "rb") as file:
        file.seek(offset)
        try:
            reader = pcsv.open_csv(
                file, read_options=pcsv.ReadOptions(column_names=names, block_size=block_size),
                parse_options=parse_options,
                convert_options=pcsv.ConvertOptions(column_types=as_text,
                                                    strings_can_be_null=False))
            # Date-times in other columns stay text exactly as written (as read_table).
            temporal = {field.name: pa.string() for field in reader.schema
                        if pa.types.is_temporal(field.type) and field.name not in as_text}
            if temporal:
                file.seek(offset)
                reader = pcsv.open_csv(
                    file, read_options=pcsv.ReadOptions(column_names=names,
                                                        block_size=block_size),
                    parse_options=parse_options,
                    convert_options=pcsv.ConvertOptions(column_types={**as_text, **temporal},
                                                        strings_can_be_null=False))
            for batch in reader:
                if batch.num_rows:
                    yield _csv_table(batch, names, candidate, time_column is not None, path)
        except pa.ArrowInvalid as error:
            if "conversion error" in str(error).lower() or "in CSV column" in str(error):
                raise InputError(f"{path}: a column changes type part way ({error}); read "
                                 "the file whole (no --block-rows)") from error
            raise _csv_error(path, error) from error


def _parquet_pieces(path: Path, time_column, rows: int) -> Iterator[Table]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        file = pq.ParquetFile(path)
    except (pa.ArrowException, OSError) as error:
        raise InputError(f"{path} is not a readable Parquet file ({error}); give a Parquet "
                         "file or use the extension of its real format") from error
    metadata = file.schema_arrow.metadata
    for batch in file.iter_batches(batch_size=rows):
        if batch.num_rows:
            yield _parquet_table(pa.Table.from_batches([batch]), metadata, time_column, path)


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
