"""Telemetry tables read a block of rows at a time (bounded memory).

:func:`iter_tables` reads CSV and Parquet files in pieces of about ``rows``
rows, each a :class:`~boresight.telemetry.readers.Table` exactly as
:func:`~boresight.telemetry.readers.read_table` would give those rows (PX4 ULog
logs and CCSDS packet files are read whole: their libraries load them whole).
:class:`~boresight.telemetry.writers.TableWriter` writes them back block by block.
"""

from collections.abc import Iterator
from pathlib import Path

from boresight.errors import InputError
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
    read_table,
)

__all__ = ["iter_tables"]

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
