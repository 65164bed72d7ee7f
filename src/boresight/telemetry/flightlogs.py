"""PX4 ULog flight logs and CCSDS space packets, read into a :class:`~.readers.Table`.

:func:`boresight.telemetry.readers.read_table` dispatches here by extension; pyulog and
ccsdspy are imported only when one of these formats is read.
"""

import contextlib
import csv
import io
import logging
import re
import warnings
from pathlib import Path

import numpy as np

from boresight.errors import BoresightWarning, InputError
from boresight.telemetry.table import Table, _missing_column

_CCSDS_HEADER_BITS = 48


# ----------------------------------------------------------------------------- ULog


def _topic_specs(topics, path):
    if topics is None:
        return None
    if isinstance(topics, str):
        topics = [topics]
    specs = []
    for spec in topics:
        if not isinstance(spec, str) or not spec.strip():
            raise InputError(f"{path}: topics must be topic names like 'vehicle_attitude', "
                             f"not {spec!r}")
        name, _, instance = spec.strip().partition(":")
        if instance and not instance.isdigit():
            raise InputError(f"{path}: topic {spec!r}: the instance after ':' must be a "
                             "number, as in 'sensor_accel:1'")
        specs.append((spec.strip(), name, int(instance or 0)))
    if not specs:
        raise InputError(f"{path}: topics= is empty; name at least one topic")
    if len({(name, instance) for _, name, instance in specs}) != len(specs):
        raise InputError(f"{path}: a topic is named twice in topics={list(topics)}")
    return specs


def _load_ulog(path, names):
    from pyulog import ULog

    captured = io.StringIO()
    try:
        # pyulog prints its complaints to standard output, where they would mix with a
        # command's output: capture them, and warn about a damaged log below.
        with open(path, "rb") as file, contextlib.redirect_stdout(captured):
            ulog = ULog(file, message_name_filter_list=names)
    except Exception as error:                     # pyulog raises many kinds on bad input
        raise InputError(f"{path} is not a readable ULog file ({error}); give a PX4 .ulg "
                         "log or use the extension of its real format") from error
    if ulog.file_corruption:
        detail = captured.getvalue().strip().splitlines()
        warnings.warn(f"{path}: the ULog file is damaged in places; pyulog skipped the "
                      f"damaged parts{': ' + detail[0] if detail else ''}; screen what is left "
                      "knowing samples are missing", BoresightWarning, stacklevel=4)
    return ulog


def _topic_label(data) -> str:
    return data.name if data.multi_id == 0 else f"{data.name}:{data.multi_id}"


def _topic_listing(ulog) -> str:
    entries = []
    for data in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        stamps = data.data["timestamp"]
        span = (float(stamps[-1]) - float(stamps[0])) / 1e6 if len(stamps) > 1 else 0.0
        rate = f", {(len(stamps) - 1) / span:.1f} Hz" if span > 0 else ""
        entries.append(f"{_topic_label(data)} ({len(stamps)} samples{rate})")
    return "; ".join(entries) or "(none)"


def read_ulog(path: Path, topics, time_column) -> Table:
    specs = _topic_specs(topics, path)
    ulog = _load_ulog(path, sorted({name for _, name, _ in specs}) if specs else None)
    found = {(data.name, data.multi_id): data for data in ulog.data_list}
    if specs is None:
        if len(found) != 1:
            raise InputError(f"{path}: a ULog log holds topics at different rates; choose "
                             "them (--topic NAME, repeated, on the command line; "
                             "topics=['name', ...] in Python; the first sets the rows). "
                             f"Topics: {_topic_listing(ulog)}")
        (data,) = found.values()
        specs = [(_topic_label(data), data.name, data.multi_id)]
    missing = [spec for spec, name, instance in specs if (name, instance) not in found]
    if missing:
        listing = _topic_listing(_load_ulog(path, None))
        raise InputError(f"{path}: no topic {', '.join(map(repr, missing))} with samples in "
                         f"this log; the topics are: {listing}")
    columns: dict[str, np.ndarray] = {}
    rows = None
    for index, (spec, name, instance) in enumerate(specs):
        data = found[(name, instance)].data
        stamps = np.asarray(data["timestamp"], dtype=np.uint64)
        if len(stamps) == 0:
            raise InputError(f"{path}: topic {spec!r} has no samples; choose another topic")
        seconds = stamps.astype(np.float64) / 1e6  # microseconds below 2**53: exact, then /1e6
        if index == 0:
            rows = stamps
            columns["timestamp"] = seconds
            for field, values in data.items():
                if field != "timestamp":
                    columns[f"{spec}.{field}"] = np.asarray(values)
            continue
        order = np.argsort(stamps, kind="stable")
        held = np.searchsorted(stamps[order], rows, side="right") - 1
        valid = held >= 0
        take = order[np.where(valid, held, 0)]
        columns[f"{spec}.timestamp"] = np.where(valid, seconds[take], np.nan)
        for field, values in data.items():
            if field != "timestamp":
                values = np.asarray(values, dtype=np.float64)
                columns[f"{spec}.{field}"] = np.where(valid, values[take], np.nan)
    if time_column is not None and time_column not in columns:
        raise InputError(_missing_column(time_column, columns, path, what="time column"))
    return Table(columns, time_column=time_column or "timestamp", source=str(path))


# ---------------------------------------------------------------------------- CCSDS


@contextlib.contextmanager
def _quiet_ccsdspy():
    """Keep ccsdspy from talking: 1.x warns, 2.x logs to standard error.

    It reports sequence-count gaps and packet order for every load; the table
    carries ``CCSDS_SEQUENCE_COUNT``, from which the caller sees the gaps itself.
    """
    logger = logging.getLogger("ccsdspy")
    disabled = logger.disabled
    logger.disabled = True
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=UserWarning, module=r"ccsdspy(\.|$)")
            yield
    finally:
        logger.disabled = disabled


def _import_ccsdspy():
    # ccsdspy 2.x logs an INFO line to standard error as it is imported: silence
    # INFO for the duration of the import only.
    previous = logging.root.manager.disable
    logging.disable(logging.INFO)
    try:
        import ccsdspy
    except RuntimeError as error:                  # ccsdspy 2.x: an unwritable config dir
        raise InputError(f"ccsdspy cannot start ({error}); set the environment variable "
                         "ccsdspy_CONFIGDIR to a writable folder") from error
    finally:
        logging.disable(previous)
    return ccsdspy


def _packet_walk(raw: bytes, path):
    """The APIDs and total lengths of the packets in ``raw``, checking it is CCSDS."""
    apids, lengths = [], []
    offset, size = 0, len(raw)
    while offset < size:
        if offset + 6 > size:
            raise InputError(f"{path}: the file ends inside a packet header at byte {offset} "
                             "(truncated?); give whole packets")
        first, second, _, _, high, low = raw[offset:offset + 6]
        if first >> 5 != 0:
            raise InputError(f"{path}: the packet at byte {offset} has CCSDS version "
                             f"{first >> 5}, not 0: this is not a file of CCSDS space packets "
                             "(or a frame header or other bytes precede them); give bare "
                             "space packets")
        apids.append(((first & 0x07) << 8) | second)
        lengths.append(((high << 8) | low) + 7)
        offset += lengths[-1]
    if offset != size:
        raise InputError(f"{path}: the last packet is cut short by {offset - size} bytes "
                         "(truncated file?); give whole packets")
    return np.array(apids), np.array(lengths)


def _itos_conversion(formula: str, mnemonic: str, definition):
    text = formula.strip()
    if not text:
        return None
    scale = re.fullmatch(r"[Xx]\s*\*\s*([-+0-9.eE]+)", text)
    try:
        if scale:
            return [0.0, float(scale.group(1))]
        return [float(token) for token in text.split()]
    except ValueError:
        raise InputError(f"{definition}: {mnemonic}: conversion formula {formula!r} is not "
                         "understood; write polynomial coefficients 'c0 c1 ...' or 'X*k'") \
            from None


def _itos_fields(rows, header, definition, ccsdspy):
    """ccsdspy fields, conversions and units from an ITOS spreadsheet export."""
    index = {name: header.index(name) for name in header}
    fields, conversions = [], {}

    def cell(row, name):
        position = index.get(name)
        return row[position].strip() if position is not None and position < len(row) else ""

    for line, row in enumerate(rows, start=2):
        mnemonic = cell(row, "Mnemonic")
        if not mnemonic:
            continue
        try:
            offset = 8 * int(cell(row, "Start Byte")) + int(cell(row, "Start Bit"))
            size = int(cell(row, "Data Size"))
        except ValueError:
            raise InputError(f"{definition}: line {line} ({mnemonic}): Start Byte, Start Bit "
                             "and Data Size must be whole numbers") from None
        if offset < _CCSDS_HEADER_BITS:
            continue                                # the primary header: ccsdspy decodes it
        kind = re.fullmatch(r"([UIF])(\d+)", cell(row, "Type"))
        if not kind:
            raise InputError(f"{definition}: line {line} ({mnemonic}): type "
                             f"{cell(row, 'Type')!r} is not handled; use U/I/F with byte "
                             "order digits, as in U12 or F1234")
        data_type = {"U": "uint", "I": "int", "F": "float"}[kind.group(1)]
        digits = kind.group(2)
        if digits == "".join(str(i) for i in range(1, len(digits) + 1)):
            order = "big"
        elif size == 8 * len(digits) and offset % 8 == 0:
            order = digits
        else:
            raise InputError(f"{definition}: line {line} ({mnemonic}): byte order {digits} on "
                             f"a {size}-bit field that is not whole bytes is not handled")
        try:
            fields.append(ccsdspy.PacketField(name=mnemonic, data_type=data_type,
                                              bit_length=size, bit_offset=offset,
                                              byte_order=order))
        except (ValueError, TypeError) as error:
            raise InputError(f"{definition}: line {line} ({mnemonic}): {error}") from error
        coefficients = _itos_conversion(cell(row, "Conversion Formula"), mnemonic, definition)
        if coefficients is not None:
            conversions[mnemonic] = coefficients
    if not fields:
        raise InputError(f"{definition}: no fields after the primary header; check the file")
    return fields, conversions


def _packet_definition(definition, ccsdspy):
    if definition is None:
        raise InputError("CCSDS packets are not self-describing: pass packet_definition= a CSV "
                         "file of the packet's fields (ccsdspy's name,data_type,bit_length "
                         "format, or an ITOS telemetry spreadsheet export)")
    definition = Path(definition)
    if not definition.is_file():
        raise InputError(f"packet definition {definition} does not exist; check the path")
    try:
        with open(definition, newline="", encoding="utf-8-sig") as file:
            rows = list(csv.reader(file))
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError(f"packet definition {definition} cannot be read as CSV ({error})") \
            from error
    if not rows:
        raise InputError(f"packet definition {definition} is empty; give its fields")
    header = [name.strip() for name in rows[0]]
    if {"name", "data_type", "bit_length"} <= set(header):
        if definition.suffix != ".csv":
            raise InputError(f"packet definition {definition}: ccsdspy needs the extension "
                             ".csv; rename the file")
        try:
            packet = ccsdspy.FixedLength.from_file(str(definition))
        except (ValueError, KeyError, TypeError, RuntimeError) as error:
            raise InputError(f"packet definition {definition} is not a valid fixed-length "
                             f"ccsdspy definition ({error}); fix it") from error
        return packet, {}, definition
    if {"Mnemonic", "Type", "Start Byte", "Start Bit", "Data Size"} <= set(header):
        fields, conversions = _itos_fields(rows[1:], header, definition, ccsdspy)
        return ccsdspy.FixedLength(fields), conversions, definition
    raise InputError(f"packet definition {definition}: unknown layout (header {header[:6]}); "
                     "give columns name,data_type,bit_length[,bit_offset] (ccsdspy) or "
                     "Mnemonic,Type,Start Byte,Start Bit,Data Size (ITOS)")


def _header_time(columns):
    """Seconds and ISO text from ``<PKT>_HDR_YEAR/DAY/HOUR/MIN/SEC/USEC`` fields, or None."""
    parts = ("YEAR", "DAY", "HOUR", "MIN", "SEC", "USEC")
    for name in columns:
        if not name.endswith("_HDR_YEAR"):
            continue
        prefix = name[: -len("YEAR")]
        if not all(prefix + part in columns for part in parts):
            continue
        year, day, hour, minute, second, micro = (columns[prefix + part].astype(np.int64)
                                                  for part in parts)
        valid = ((year >= 1970) & (day >= 1) & (day <= 366) & (hour < 24) & (minute < 60)
                 & (second < 61) & (micro < 1_000_000))
        if not valid.all():
            return None
        days = (year - 1970).astype("datetime64[Y]").astype("datetime64[D]").astype(np.int64)
        seconds = (days + day - 1) * 86400 + hour * 3600 + minute * 60 + second
        micros = seconds * 1_000_000 + micro
        text = np.datetime_as_string(micros.astype("datetime64[us]")).astype(object)
        return micros.astype(np.float64) / 1e6, text
    return None


def read_ccsds(path: Path, definition, time_column) -> Table:
    ccsdspy = _import_ccsdspy()
    packet, conversions, definition = _packet_definition(definition, ccsdspy)
    raw = path.read_bytes()
    apids, lengths = _packet_walk(raw, path)
    if len(set(apids.tolist())) > 1:
        counts = ", ".join(f"{apid} ({count} packets)"
                           for apid, count in zip(*np.unique(apids, return_counts=True),
                                                  strict=True))
        raise InputError(f"{path}: the file mixes APIDs {counts}; one packet definition "
                         "decodes one APID: split the file first (python -m ccsdspy split "
                         f"{path.name}) and read the APID you want")
    if len(set(lengths.tolist())) > 1:
        raise InputError(f"{path}: the packets have different lengths "
                         f"({sorted(set(lengths.tolist()))} bytes); Boresight reads "
                         "fixed-length packets only")
    try:
        with _quiet_ccsdspy():
            decoded = packet.load(io.BytesIO(raw), include_primary_header=True)
    except (ValueError, RuntimeError, IndexError, KeyError) as error:
        raise InputError(f"{path}: the packets do not fit the definition {definition} "
                         f"({error}); check that it describes APID {int(apids[0])}") from error
    columns: dict[str, np.ndarray] = {}
    for name, values in decoded.items():
        values = np.asarray(values)
        if values.dtype.byteorder not in "=|":
            values = values.astype(values.dtype.newbyteorder("="))
        if name in conversions:
            coefficients = conversions[name]
            raw_values, values = values.astype(np.float64), np.zeros(len(values))
            for coefficient in reversed(coefficients):  # Horner: c0 + x (c1 + x (c2 ...))
                values = values * raw_values + coefficient
        if values.ndim == 1:
            columns[name] = values
            continue
        for position in np.ndindex(values.shape[1:]):
            label = ",".join(map(str, position))
            columns[f"{name}[{label}]"] = values[(slice(None), *position)]
    time_text = None
    if time_column is None and "time" not in columns:
        built = _header_time(columns)
        if built is not None:
            columns = {"time": built[0], **columns}
            time_column, time_text = "time", built[1]
    elif time_column is not None and time_column not in columns:
        raise InputError(_missing_column(time_column, columns, path, what="time column"))
    if time_column is not None and time_text is None:
        columns[time_column] = np.asarray(columns[time_column], dtype=np.float64)
    return Table(columns, time_column=time_column, source=str(path), time_text=time_text)
