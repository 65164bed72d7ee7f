"""Reading telemetry into one simple in-memory form, the :class:`Table`.

Telemetry comes in many containers; screening needs only named 1-D columns of
equal length and, where there is one, a time column.  :func:`read_table` picks
the reader by the file's extension:

=====================  ==========================================================
extension              reader
=====================  ==========================================================
``.csv``, ``.txt``     ``pyarrow.csv``; leading ``#`` comment lines are skipped
``.parquet``           ``pyarrow.parquet``
``.ulg``               PX4 ULog flight logs, through ``pyulog``: pass ``topics=``
``.tlm .bin .dat``     CCSDS space packets, through ``ccsdspy``: pass
                       ``packet_definition=``
=====================  ==========================================================

Column names are kept exactly as the file spells them, so that a checks file
names them as the user sees them.  A time column given as ISO 8601 date-times
(``2020-11-15 00:34:04.529``; UTC unless the text carries an offset) becomes
float64 seconds since the Unix epoch, and its original text is kept in
:attr:`Table.time_text` for outputs to echo.  :mod:`.writers` writes a table
back to CSV or Parquet atomically, so that values round-trip exactly.

Everything a user can get wrong (a missing, empty or truncated file, a file of
another type, ragged rows, an unknown column) raises
:class:`~boresight.errors.InputError`, whose message names the file and the fix.
Input files are only read, never changed; nothing here uses the network.

Notes
-----
* CSV: a file whose first line starts with ``#`` has a preamble.  Everything up
  to the last ``#`` line among the first 200 lines is skipped, including the
  lines between comments (ESA WebMUST exports list their parameters there).  The
  next line is the header, unless it already holds values (a number or an ISO
  date): then the last ``#`` line, without the ``#``, is the header, as in the
  OPS-SAT export ``# DATE TIME,CADC1002 - AVG - 1 Non [OPSSAT],...``.  The
  delimiter is ``,``, or tab or ``;`` when the header has no comma.  Only the
  time column is parsed as date-times; other date-time columns stay text.
* ULog: several topics are put on the first topic's samples by zero-order hold.
* CCSDS: only fixed-length packets of one APID per file (split mixed files with
  ``python -m ccsdspy split``).
* pyulog prints complaints to standard output, ccsdspy 1.x warns and 2.x logs to
  standard error about every sequence-count gap (and as it is imported); all of
  that is kept out of a command's output.  A damaged ULog gives one
  :class:`~boresight.errors.BoresightWarning`; gaps are visible in the
  ``CCSDS_SEQUENCE_COUNT`` column.

Examples
--------
>>> import pathlib, tempfile
>>> path = pathlib.Path(tempfile.mkdtemp()) / "attitude.csv"
>>> _ = path.write_text("# exported by a ground system\\n# time,q0\\n"
...                     "2020-11-15 00:34:04.529,0.5\\n2020-11-15 00:34:14.517,0.25\\n")
>>> table = read_table(path)
>>> table.time_column, len(table), table.names
('time', 2, ('time', 'q0'))
>>> table.numeric("q0")
array([0.5 , 0.25])
>>> table.time_text[0], round(float(table.time[1] - table.time[0]), 6)
('2020-11-15 00:34:04.529', 9.988)
"""

import csv
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from boresight.errors import InputError
from boresight.telemetry.table import Table, _missing_column

__all__ = ["Table", "read_table", "CSV_SUFFIXES", "PARQUET_SUFFIXES",
           "ULOG_SUFFIXES", "CCSDS_SUFFIXES"]

CSV_SUFFIXES = (".csv", ".txt")
PARQUET_SUFFIXES = (".parquet",)
ULOG_SUFFIXES = (".ulg",)
CCSDS_SUFFIXES = (".tlm", ".bin", ".dat")

# A first column with one of these names (any case; a unit or suffix may follow, as in
# "time [s]" or "ts_us") is the time column by default.
_TIME_NAME = re.compile(r"\s*(t|ts|time|timestamp|date[ _-]?time|epoch|utc)\s*([\[(_ .].*)?",
                        re.IGNORECASE)
# The start of an ISO 8601 date: what tells a data row from a header row.
_DATE_START = re.compile(r"\s*[+-]?\d{4}-\d{2}-\d{2}")
# The head of a CSV file searched for the header: at most this many bytes and lines.
_HEAD_BYTES = 1 << 20
_PREAMBLE_LINES = 200


def read_table(path, *, time_column: str | None = None, packet_definition=None,
               topics: str | Iterable[str] | None = None) -> Table:
    """Read a telemetry file into a :class:`Table`, choosing the reader by extension.

    Parameters
    ----------
    path : str or os.PathLike
        The file: ``.csv``/``.txt``, ``.parquet``, ``.ulg``, or CCSDS packets
        (``.tlm``, ``.bin``, ``.dat``).
    time_column : str, optional
        The column holding time.  By default: in CSV and Parquet the first
        column, when it holds ISO 8601 date-times or is named like
        ``time``/``timestamp``/``ts``/``t`` (any case, a unit may follow, as in
        ``time [s]``), in which case it must hold numbers or date-times in every
        row; in a ULog ``timestamp``; in CCSDS packets whose definition has the
        ``<PKT>_HDR_YEAR/DAY/HOUR/MIN/SEC/USEC`` header fields (day of year
        from 1), a ``time`` column built from them; otherwise none.  Date-time
        text becomes float64 seconds since 1970-01-01 UTC, numbers stay as given.
    packet_definition : str or os.PathLike, optional
        For CCSDS packets (required): a CSV packet definition, either in
        ccsdspy's format (columns ``name, data_type, bit_length[, bit_offset]``,
        without the primary header) or the ITOS/CYGNSS telemetry spreadsheet
        export (columns ``Mnemonic, Type, Units, Start Byte, Start Bit, Data
        Size, Conversion Formula``, bits numbered from the packet's first,
        most significant bit).  From the spreadsheet, conversion formulas
        (``"c0 c1 ..."`` polynomial coefficients, or ``"X*k"``) are applied, so
        values are in the ``Units`` given.
    topics : str or list of str, optional
        For ULog logs: the topic(s) to read, ``name`` or ``name:instance``
        (``vehicle_attitude``, ``sensor_accel:1``).  Required unless the log has
        a single topic.  Columns are named ``<topic>.<field>``.  With several
        topics the rows are the first topic's samples; each other topic is
        aligned by zero-order hold (its latest sample at or before each row, NaN
        before its first sample), converted to float64, and gets a
        ``<topic>.timestamp`` column (seconds) telling which sample was held.

    Returns
    -------
    Table

    Raises
    ------
    InputError
        For a missing, empty or unreadable file, a file of another type, ragged
        CSV rows, an unknown extension, a time column that does not parse, or
        arguments that do not fit the format.
    """
    path = Path(path)
    _check_readable(path)
    suffix = path.suffix.lower()
    if topics is not None and suffix not in ULOG_SUFFIXES:
        raise InputError(f"{path}: topics= applies to ULog (.ulg) logs only; drop it")
    if packet_definition is not None and suffix not in CCSDS_SUFFIXES:
        raise InputError(f"{path}: packet_definition= applies to CCSDS packet files "
                         f"({', '.join(CCSDS_SUFFIXES)}) only; drop it")
    if suffix in CSV_SUFFIXES:
        return _read_csv(path, time_column)
    if suffix in PARQUET_SUFFIXES:
        return _read_parquet(path, time_column)
    if suffix in ULOG_SUFFIXES:
        from boresight.telemetry.flightlogs import read_ulog

        return read_ulog(path, topics, time_column)
    if suffix in CCSDS_SUFFIXES:
        from boresight.telemetry.flightlogs import read_ccsds

        return read_ccsds(path, packet_definition, time_column)
    known = ", ".join(CSV_SUFFIXES + PARQUET_SUFFIXES + ULOG_SUFFIXES + CCSDS_SUFFIXES)
    raise InputError(f"{path}: unknown telemetry file type {path.suffix or '(no extension)'!r}; "
                     f"Boresight reads {known}: convert the file or rename it to the right "
                     "extension")


# --------------------------------------------------------------------------- helpers


def _check_readable(path: Path) -> None:
    if not path.exists():
        raise InputError(f"telemetry file {path} does not exist; check the path")
    if not path.is_file():
        raise InputError(f"telemetry file {path} is not a file; give the path of a file")
    try:
        size = path.stat().st_size
        with open(path, "rb"):
            pass
    except OSError as error:
        raise InputError(f"telemetry file {path} cannot be opened ({error.strerror}); "
                         "check its permissions") from error
    if size == 0:
        raise InputError(f"telemetry file {path} is empty (0 bytes); give a file with data "
                         "(was the export or copy interrupted?)")


def _no_rows(path) -> InputError:
    return InputError(f"{path}: the file has a header but no data rows; give a file with data")


def _check_names(names, path) -> None:
    seen = set()
    for name in names:
        if name in seen:
            raise InputError(f"{path}: the column name {name!r} appears twice; give every "
                             "column its own name")
        seen.add(name)


# ------------------------------------------------------------------ Arrow to numpy


def _arrow_to_numpy(array) -> np.ndarray:
    """A pyarrow Array as a 1-D numpy array: missing numbers NaN, missing text ``""``."""
    import pyarrow as pa

    kind = array.type
    if pa.types.is_dictionary(kind):
        array = array.dictionary_decode()
        kind = array.type
    n = len(array)
    if pa.types.is_null(kind):
        return np.full(n, np.nan)
    if pa.types.is_boolean(kind):
        if array.null_count:                        # 1.0, 0.0 and NaN for the missing
            return array.cast(pa.float64()).to_numpy(zero_copy_only=False)
        return array.to_numpy(zero_copy_only=False)
    if pa.types.is_integer(kind) or pa.types.is_floating(kind):
        return array.to_numpy(zero_copy_only=False)
    if pa.types.is_decimal(kind):
        return array.cast(pa.float64()).to_numpy(zero_copy_only=False)
    if pa.types.is_string(kind) or pa.types.is_large_string(kind):
        return array.fill_null("").to_numpy(zero_copy_only=False)
    if pa.types.is_temporal(kind):
        return array.cast(pa.string()).fill_null("").to_numpy(zero_copy_only=False)
    values = np.empty(n, dtype=object)
    for i, value in enumerate(array.to_pylist()):
        values[i] = value
    return values


def _datetime_ns(values) -> np.ndarray | None:
    """Nanoseconds since the epoch of ISO 8601 text (UTC unless offset), or None."""
    import pyarrow as pa
    import pyarrow.compute as pc

    for kind in (pa.timestamp("ns"), pa.timestamp("ns", tz="UTC")):
        try:
            stamps = pc.cast(values, kind)
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
            continue
        if stamps.null_count:
            return None
        return stamps.cast(pa.int64()).to_numpy(zero_copy_only=False)
    return None


def _ns_to_seconds(ns: np.ndarray) -> np.ndarray:
    """Float64 seconds of integer nanoseconds, correctly rounded for whole microseconds."""
    ns = np.asarray(ns, dtype=np.int64)
    if np.all(ns % 1000 == 0):
        return (ns // 1000).astype(np.float64) / 1e6
    whole = ns // 1_000_000_000
    return whole.astype(np.float64) + (ns - whole * 1_000_000_000).astype(np.float64) / 1e9


def _iso_text(ns: np.ndarray) -> np.ndarray:
    """ISO 8601 text of nanoseconds since the epoch, at the coarsest exact unit."""
    unit = next((unit for unit, size in (("s", 10**9), ("ms", 10**6), ("us", 10**3))
                 if np.all(ns % size == 0)), "ns")
    return np.datetime_as_string(ns.astype("datetime64[ns]"), unit=unit).astype(object)


def _strings_to_numbers(values):
    """Text that is all numbers as int64 or float64, else None.

    Missing values are spelt as pyarrow's CSV reader spells them (empty, ``NA``,
    ``nan``, ...), so that a column read as text converts as the others did.
    """
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.csv as pcsv

    if len(values) == 0:
        return None
    missing = pa.array(pcsv.ConvertOptions().null_values, type=pa.string())
    blank = pc.is_in(pc.utf8_trim_whitespace(values), value_set=missing)
    if pc.all(blank).as_py():
        return None
    values = pc.if_else(blank, pa.scalar(None, pa.string()), values)
    for kind in (pa.int64(), pa.float64()):
        try:
            return pc.cast(values, kind)
        except pa.ArrowInvalid:
            continue
    return None


def _first_failure(values, parses) -> int:
    """The index of the first value at which ``parses(values[:i + 1])`` turns false.

    ``parses`` holds for the first value and fails for all of them; bisection.
    """
    good, bad = 1, len(values)
    while bad - good > 1:
        middle = (good + bad) // 2
        if parses(values.slice(0, middle)):
            good = middle
        else:
            bad = middle
    return good


def _assign_time(columns, arrays, candidate, explicit, path, strings_may_be_numbers):
    """Set ``columns[candidate]`` from its Arrow array; return (time_column, time_text)."""
    import pyarrow as pa

    # A first column named like a time is the time column as surely as a named one.
    explicit = explicit or bool(_TIME_NAME.fullmatch(candidate))
    array = arrays[candidate]
    kind = array.type
    is_text = pa.types.is_string(kind) or pa.types.is_large_string(kind)
    if is_text and strings_may_be_numbers:
        numbers = _strings_to_numbers(array)
        if numbers is not None:
            array, kind, is_text = numbers, numbers.type, False
    if is_text:
        ns = _datetime_ns(array)
        if ns is not None:
            columns[candidate] = _ns_to_seconds(ns)
            text = array.to_numpy(zero_copy_only=False)
            return candidate, text
        first_ok = len(array) > 0 and _datetime_ns(array.slice(0, 1)) is not None
        if first_ok:
            row = _first_failure(array, lambda part: _datetime_ns(part) is not None)
            raise InputError(f"{path}: the time column {candidate!r} holds date-times, but data "
                             f"row {row + 1} ({array[row].as_py()!r}) does not parse as an ISO "
                             "8601 date-time like the rows before it; fix that row")
        columns[candidate] = _arrow_to_numpy(array)
        if explicit:
            first = array[0].as_py() if len(array) else None
            raise InputError(f"{path}: the time column {candidate!r} holds neither numbers nor "
                             f"ISO 8601 date-times (first value {first!r}); write it as "
                             "seconds or as date-times like 2020-11-15 00:34:04.529, or pass "
                             "time_column= another column")
        return None, None
    if pa.types.is_timestamp(kind) or pa.types.is_date(kind):
        stamps = array.to_numpy(zero_copy_only=False).astype("datetime64[ns]")
        if np.isnat(stamps).any():
            return _not_time(columns, array, candidate, explicit, path, "missing date-times")
        ns = stamps.astype(np.int64)
        columns[candidate] = _ns_to_seconds(ns)
        return candidate, _iso_text(ns)
    if pa.types.is_integer(kind) or pa.types.is_floating(kind):
        if not explicit:
            columns[candidate] = _arrow_to_numpy(array)
            return None, None
        values = _arrow_to_numpy(array).astype(np.float64)
        if not np.isfinite(values).all():
            return _not_time(columns, array, candidate, explicit, path,
                             f"{int((~np.isfinite(values)).sum())} empty or non-finite values")
        columns[candidate] = values
        return candidate, None
    return _not_time(columns, array, candidate, explicit, path, f"values of type {kind}")


def _not_time(columns, array, candidate, explicit, path, what):
    if explicit:
        raise InputError(f"{path}: the time column {candidate!r} has {what}; a time column "
                         "needs a number or date-time in every row: fix those rows, or pass "
                         "time_column= another column")
    columns[candidate] = _arrow_to_numpy(array)
    return None, None


# ------------------------------------------------------------------------------ CSV


def _split_fields(text: str, delimiter: str) -> list[str]:
    return next(csv.reader([text], delimiter=delimiter), [])


def _looks_like_data(fields) -> bool:
    for field in fields:
        if _DATE_START.match(field):
            return True
        try:
            float(field)
        except ValueError:
            continue
        return True
    return False


def _csv_layout(path: Path):
    """Where the data start, the column names and the delimiter of a CSV file.

    Leading lines starting with ``#`` are comments.  Everything up to the last
    comment line among the first lines is skipped, including lines between the
    comments (the parameter lists of ESA WebMUST exports); the next line is the
    header, unless it already holds data, in which case the last comment line,
    without its ``#``, is the header.
    """
    with open(path, "rb") as file:
        head = file.read(_HEAD_BYTES)
        whole = len(file.read(1)) == 0
    if b"\x00" in head:
        raise InputError(f"{path}: this is a binary file, not CSV text; give a CSV file or "
                         "use the extension of its real format")
    lines = head.split(b"\n")
    if not whole and len(lines) > 1:
        lines = lines[:-1]                          # the last line may be cut short
    ends = np.cumsum([len(line) + 1 for line in lines]).tolist()

    def text(index):
        try:
            value = lines[index].decode("utf-8-sig" if index == 0 else "utf-8")
        except UnicodeDecodeError:
            raise InputError(f"{path}: line {index + 1} is not UTF-8 text; save the file as "
                             "UTF-8 CSV") from None
        return value.rstrip("\r")

    def next_line(start):
        for index in range(start, len(lines)):
            if text(index).strip():
                return index
        return None

    first = next_line(0)
    if first is None:
        raise InputError(f"{path}: the file holds only blank lines; give a file with data")
    header_line, names_text, row_fields = first, text(first), None
    if names_text.startswith("#"):
        last = max(i for i in range(min(len(lines), _PREAMBLE_LINES))
                   if text(i).startswith("#"))
        following = next_line(last + 1)
        if following is None:
            raise InputError(f"{path}: the file holds only '#' comment lines; give a file "
                             "with data")
        header_line, names_text = following, text(following)
        fields = _split_fields(names_text, _delimiter(names_text))
        if _looks_like_data(fields):               # no header of its own: the comment is it
            header_line, names_text, row_fields = last, text(last)[1:].strip(), fields
    delimiter = _delimiter(names_text)
    names = _split_fields(names_text, delimiter)
    if row_fields is not None and len(names) != len(row_fields):
        raise InputError(f"{path}: the header taken from the last '#' line (line "
                         f"{header_line + 1}, {len(names)} names) does not match the first "
                         f"data row ({len(row_fields)} fields); add a header line")
    if row_fields is None and names and all(_looks_like_data([name]) for name in names):
        raise InputError(f"{path}: the first line ({names_text[:60]!r}) holds values, not "
                         "column names; add a header line naming the columns")
    names = [name if name != "" else f"Unnamed: {i}" for i, name in enumerate(names)]
    _check_names(names, path)
    return ends[header_line], names, delimiter


def _delimiter(line: str) -> str:
    if "," in line:
        return ","
    for candidate in ("\t", ";"):
        if candidate in line:
            return candidate
    return ","


def _read_csv(path: Path, time_column) -> Table:
    import pyarrow as pa
    import pyarrow.csv as pcsv

    offset, names, candidate, parse_options = _csv_options(path, time_column)
    as_text = {candidate: pa.string()}
    for _attempt in range(2):
        with open(path, "rb") as file:
            file.seek(offset)
            if not file.read(1):
                raise _no_rows(path)
            file.seek(offset)
            try:
                arrow = pcsv.read_csv(
                    file,
                    read_options=pcsv.ReadOptions(column_names=names),
                    parse_options=parse_options,
                    convert_options=pcsv.ConvertOptions(column_types=as_text,
                                                        strings_can_be_null=False))
            except pa.ArrowInvalid as error:
                raise _csv_error(path, error) from error
        # Date-times in other columns stay text exactly as written: re-read those as text.
        temporal = [field.name for field in arrow.schema
                    if pa.types.is_temporal(field.type) and field.name not in as_text]
        if not temporal:
            break
        as_text.update(dict.fromkeys(temporal, pa.string()))
    if arrow.num_rows == 0:
        raise _no_rows(path)
    return _csv_table(arrow, names, candidate, time_column is not None, path)


def _csv_options(path: Path, time_column):
    """Where the data start, the column names, the time column candidate, and the
    pyarrow parse options of a CSV file."""
    import pyarrow.csv as pcsv

    offset, names, delimiter = _csv_layout(path)
    if time_column is not None and time_column not in names:
        raise InputError(_missing_column(time_column, dict.fromkeys(names), path,
                                         what="time column"))
    candidate = time_column if time_column is not None else names[0]
    return offset, names, candidate, pcsv.ParseOptions(delimiter=delimiter)


def _csv_table(arrow, names, candidate, explicit: bool, path) -> Table:
    """The :class:`Table` of CSV rows read by pyarrow (a table or a record batch)."""
    arrays = {name: _whole(arrow.column(i)) for i, name in enumerate(names)}
    columns = {name: None for name in names}
    for name, array in arrays.items():
        if name != candidate:
            columns[name] = _arrow_to_numpy(array)
    time_name, time_text = _assign_time(columns, arrays, candidate, explicit, path,
                                        strings_may_be_numbers=True)
    return Table(columns, time_column=time_name, source=str(path), time_text=time_text)


def _whole(column):
    """One Arrow array of a table's (chunked) or a record batch's column."""
    return column.combine_chunks() if hasattr(column, "combine_chunks") else column


def _csv_error(path, error) -> InputError:
    message = str(error).strip()
    if "Expected" in message and "columns" in message:
        return InputError(f"{path}: ragged rows: {message}; every row needs as many fields as "
                          "the header: fix or remove the short or long rows")
    return InputError(f"{path} cannot be read as CSV: {message}; fix the file (one header "
                      "line, then rows of comma-separated values)")


# -------------------------------------------------------------------------- Parquet

_TIME_METADATA = b"boresight.time_column"


def _read_parquet(path: Path, time_column) -> Table:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        arrow = pq.read_table(path)
    except (pa.ArrowException, OSError) as error:
        raise InputError(f"{path} is not a readable Parquet file ({error}); give a Parquet "
                         "file or use the extension of its real format") from error
    if arrow.num_rows == 0:
        raise _no_rows(path)
    return _parquet_table(arrow, arrow.schema.metadata, time_column, path)


def _parquet_table(arrow, metadata, time_column, path) -> Table:
    """The :class:`Table` of Parquet rows read by pyarrow (a table or a record batch)."""
    import pyarrow as pa

    metadata = metadata or {}
    arrow = arrow.flatten()
    names = list(arrow.schema.names)
    _check_names(names, path)
    if not names:
        raise InputError(f"{path}: the Parquet file has no columns; give a file with data")
    recorded = metadata.get(_TIME_METADATA, b"").decode() or None
    explicit = time_column is not None
    candidate = time_column or (recorded if recorded in names else names[0])
    if explicit and candidate not in names:
        raise InputError(_missing_column(candidate, dict.fromkeys(names), path,
                                         what="time column"))
    arrays = {name: _whole(arrow.column(i)) for i, name in enumerate(names)}
    columns: dict[str, np.ndarray] = {}
    for name, array in arrays.items():
        if name == candidate:
            columns[name] = None                    # filled by _assign_time, in place
        elif pa.types.is_fixed_size_list(array.type) and array.null_count == 0:
            size = array.type.list_size
            values = _arrow_to_numpy(array.flatten()).reshape(len(array), size)
            for i in range(size):
                columns[f"{name}[{i}]"] = values[:, i]
        else:
            columns[name] = _arrow_to_numpy(array)
    time_name, time_text = _assign_time(columns, arrays, candidate,
                                        explicit or recorded == candidate, path,
                                        strings_may_be_numbers=False)
    _check_names(columns, path)
    return Table(columns, time_column=time_name, source=str(path), time_text=time_text)
