"""Reading telemetry into a Table: the real files of ../shared/data/telemetry (their
MANIFEST lists what is known of each), exact round trips through write_table, and the
errors that bad input gives."""

import hashlib
import os
from datetime import UTC, datetime

import numpy as np
import pytest

from boresight.errors import BoresightWarning, InputError
from boresight.telemetry.readers import Table, read_table
from boresight.telemetry.writers import write_table

OPSSAT_Q = ["CADC1002 - AVG - 1 Non [OPSSAT]", "CADC1003 - AVG - 1 Non [OPSSAT]",
            "CADC1004 - AVG - 1 Non [OPSSAT]", "CADC1005 - AVG - 1 Non [OPSSAT]"]
ATTITUDE_Q = [f"vehicle_attitude.q[{i}]" for i in range(4)]


def telemetry(data_dir, *parts):
    return data_dir.joinpath("telemetry", *parts)


def bits(values):
    """The raw bytes of an array, so that equality means bitwise equality (NaN too)."""
    return np.ascontiguousarray(values).tobytes()


def assert_same_table(read, written):
    assert read.names == written.names
    assert read.time_column == written.time_column
    for name in written.names:
        a, b = read.column(name), written.column(name)
        if b.dtype.kind == "O":
            assert a.tolist() == b.tolist(), name
        else:
            assert a.dtype == b.dtype, name
            assert bits(a) == bits(b), name
    if written.time_text is None:
        assert read.time_text is None
    else:
        assert read.time_text.tolist() == written.time_text.tolist()


# ----------------------------------------------------------------------- real files


@pytest.fixture(scope="module")
def opssat(data_dir):
    return read_table(telemetry(data_dir, "opssat", "O_Q_FB_FI_EST.csv"))


@pytest.fixture(scope="module")
def px4_path(data_dir):
    return telemetry(data_dir, "px4", "sample.ulg")


@pytest.fixture(scope="module")
def cygnss(data_dir):
    return read_table(telemetry(data_dir, "cygnss_ccsds", "apid00392.tlm"),
                      packet_definition=telemetry(data_dir, "cygnss_ccsds", "defs",
                                                  "ENG_ADCS.csv"))


@pytest.mark.real_data
def test_opssat_header_is_the_last_comment_line_and_time_is_utc_seconds(opssat):
    """The WebMUST export: 18 preamble lines (comments and metadata), then the header
    '# DATE TIME,CADC1002 - AVG - 1 Non [OPSSAT],...' as the last comment line."""
    assert len(opssat) == 18_044
    assert opssat.names == ("DATE TIME", *OPSSAT_Q)
    assert opssat.time_column == "DATE TIME"
    first = datetime(2020, 11, 15, 0, 34, 4, 529_000, tzinfo=UTC).timestamp()
    assert opssat.time[0] == first == 1_605_400_444.529
    assert opssat.time_text[0] == "2020-11-15 00:34:04.529"
    assert opssat.time_text[-1] == "2020-11-29 23:39:50.611"
    gaps = np.diff(opssat.time)
    assert np.all(gaps > 0)
    assert np.median(gaps) == pytest.approx(10.0, abs=0.05)       # 10 s nominal
    assert gaps.max() / 3600 == pytest.approx(26.9, abs=0.05)     # the longest gap, 26.9 h


@pytest.mark.real_data
def test_opssat_known_corrupted_quaternions(opssat):
    """The MANIFEST's facts: 57 rows all zero, 15 with the 4th component exactly 0 and
    norm 0.83-0.998, 72 in all with |‖q‖ - 1| > 1e-3."""
    q = np.column_stack([opssat.numeric(name) for name in OPSSAT_Q])
    norm = np.linalg.norm(q, axis=1)
    zero = np.all(q == 0, axis=1)
    off = np.abs(norm - 1) > 1e-3
    assert zero.sum() == 57
    assert off.sum() == 72
    fourth_zero = off & ~zero
    assert fourth_zero.sum() == 15 and np.all(q[fourth_zero, 3] == 0)
    assert 0.83 < norm[fourth_zero].min() and norm[fourth_zero].max() < 0.999


@pytest.mark.real_data
def test_reading_leaves_the_input_unchanged(data_dir):
    path = telemetry(data_dir, "opssat", "O_Q_FB_FI_EST.csv")
    before = hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns
    read_table(path)
    assert (hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns) == before


@pytest.mark.real_data
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_real_table_round_trips_exactly(opssat, tmp_path, suffix):
    path = write_table(opssat, tmp_path / f"opssat{suffix}")
    assert_same_table(read_table(path), opssat)


@pytest.mark.real_data
def test_px4_vehicle_attitude_is_unit_quaternions_over_69_s(px4_path):
    table = read_table(px4_path, topics=["vehicle_attitude"])
    assert table.time_column == "timestamp"
    assert len(table) == 6461
    q = np.column_stack([table.numeric(name) for name in ATTITUDE_Q])
    assert np.max(np.abs(np.linalg.norm(q, axis=1) - 1)) < 1e-6
    time = table.time
    assert np.all(np.diff(time) > 0)
    assert time[-1] - time[0] == pytest.approx(69.0, abs=0.5)
    assert (len(time) - 1) / (time[-1] - time[0]) == pytest.approx(93.7, abs=0.1)   # Hz


@pytest.mark.real_data
def test_px4_second_topic_is_held_from_its_latest_sample(px4_path):
    """sensor_combined (248 Hz) on the vehicle_attitude rows (94 Hz): each row gets the
    latest sensor sample at or before it, as read on its own."""
    both = read_table(px4_path, topics=["vehicle_attitude", "sensor_combined"])
    alone = read_table(px4_path, topics="sensor_combined")
    assert len(both) == 6461
    held = both.numeric("sensor_combined.timestamp")
    known = ~np.isnan(held)
    assert np.all(held[known] <= both.time[known])
    assert np.all(both.time[~known] < alone.time[0])
    index = np.searchsorted(alone.time, both.time, side="right") - 1
    assert np.array_equal(held[known], alone.time[index[known]])
    gyro = "sensor_combined.gyro_rad[0]"
    assert np.array_equal(both.numeric(gyro)[known], alone.numeric(gyro)[index[known]])
    assert np.all(np.isnan(both.numeric(gyro)[~known]))


@pytest.mark.real_data
def test_px4_damaged_log_warns_and_keeps_the_rest(px4_path, tmp_path):
    damaged = bytearray(px4_path.read_bytes())
    middle = len(damaged) // 2
    damaged[middle:middle + 64] = bytes(range(64))
    path = tmp_path / "damaged.ulg"
    path.write_bytes(damaged)
    with pytest.warns(BoresightWarning, match="damaged.ulg: the ULog file is damaged"):
        table = read_table(path, topics="vehicle_attitude")
    assert 6000 < len(table) < 6461


@pytest.mark.real_data
def test_px4_topics_must_be_named(px4_path):
    with pytest.raises(InputError,
                       match=r"--topic NAME.*topics=.*vehicle_attitude \(6461 samples, 93\.7 Hz\)"):
        read_table(px4_path)
    with pytest.raises(InputError, match="no topic 'vehicle_atitude'.*vehicle_attitude"):
        read_table(px4_path, topics=["vehicle_atitude"])


@pytest.mark.real_data
def test_cygnss_adcs_orbit_and_attitude(cygnss):
    """APID 392 ENG_ADCS: position in m and velocity in m/s (the definition's Units),
    ‖r‖ ≈ 6907.6 km, ‖v‖ ≈ 7593.5 m/s, and a unit LVLH quaternion."""
    assert len(cygnss) == 4
    assert np.all(cygnss.numeric("CCSDS_APID") == 392)
    r = np.linalg.norm([cygnss.numeric(f"ADCS_FSW_PVECI_R{i}") for i in (1, 2, 3)], axis=0)
    v = np.linalg.norm([cygnss.numeric(f"ADCS_FSW_PVECI_V{i}") for i in (1, 2, 3)], axis=0)
    q = np.linalg.norm([cygnss.numeric(f"ADCS_FSW_QWLVLH_Q{i}") for i in (1, 2, 3, 4)], axis=0)
    assert np.all(np.abs(r / 1000 - 6907.6) < 1.0)
    assert np.all(np.abs(v - 7593.5) < 1.0)
    assert np.all(np.abs(q - 1) < 1e-6)
    # The sequence counts have gaps (every 10th packet of the APID was kept).
    assert np.diff(cygnss.numeric("CCSDS_SEQUENCE_COUNT")).tolist() == [10, 10, 10]


@pytest.mark.real_data
def test_cygnss_time_comes_from_the_packet_header(cygnss):
    """2022, day 84 (25 March), 21:43:34.032351 UTC, then every 10 s."""
    assert cygnss.time_column == "time"
    assert cygnss.time_text[0] == "2022-03-25T21:43:34.032351"
    start = datetime(2022, 3, 25, 21, 43, 34, 32_351, tzinfo=UTC).timestamp()
    assert cygnss.time[0] == start
    assert np.diff(cygnss.time) == pytest.approx([10.0, 10.0, 10.0], abs=0.01)


@pytest.mark.real_data
def test_cygnss_conversion_formula_gives_deg_per_s(data_dir, cygnss, tmp_path):
    """OMEGAB1 is telemetered in rad/s; the definition converts it with '0 57.29577951'
    to the deg/s of its Units column.  A ccsdspy-format definition reads the raw value."""
    definition = tmp_path / "omega.csv"
    definition.write_text("name,data_type,bit_length,bit_offset\n"
                          "OMEGAB1,float,32,176\n")
    raw = read_table(telemetry(data_dir, "cygnss_ccsds", "apid00392.tlm"),
                     packet_definition=definition)
    assert raw.time_column is None
    expected = raw.numeric("OMEGAB1") * 57.29577951
    assert np.array_equal(cygnss.numeric("ADCS_FSW_OMEGAB1"), expected)


@pytest.mark.real_data
def test_ccsds_mixed_apids_and_missing_definition_are_refused(data_dir):
    definition = telemetry(data_dir, "cygnss_ccsds", "defs", "ENG_ADCS.csv")
    mixed = telemetry(data_dir, "cygnss_ccsds",
                      "CYGNSS_F7_L0_2022_086_10_15_V01_F__first101pkts.tlm")
    with pytest.raises(InputError, match=r"mixes APIDs .*392 \(4 packets\).*split"):
        read_table(mixed, packet_definition=definition)
    with pytest.raises(InputError, match="packet_definition="):
        read_table(telemetry(data_dir, "cygnss_ccsds", "apid00392.tlm"))


# ------------------------------------------------------------------ synthetic files


def awkward_table(source="<memory>"):
    floats = np.array([0.1, -0.0, np.nan, 1e-310, np.inf, -np.inf, 1.7976931348623157e308,
                       1 / 3])
    rng = np.random.default_rng(7)
    return Table({"time": np.arange(8) * 0.1 + 1.6e9,
                  "x": floats,
                  "y": rng.standard_normal(8) * 10.0 ** rng.integers(-300, 300, 8),
                  "count": np.arange(-3, 5, dtype=np.int64),
                  "mode": np.array(["A", "B, quoted", "", "C", "é", "D", "E", "F"], dtype=object)},
                 time_column="time", source=source)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_is_bitwise_including_nan_and_extremes(tmp_path, suffix):
    table = awkward_table()
    path = write_table(table, tmp_path / f"t{suffix}")
    assert_same_table(read_table(path), table)
    assert os.listdir(tmp_path) == [path.name]           # no temporary left behind


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_keeps_the_time_text(tmp_path, suffix):
    source = tmp_path / "in.csv"
    source.write_text("utc,a\n2020-11-15T00:34:04.5Z,1\n2020-11-15T01:34:04.5+01:00,\n")
    table = read_table(source)
    assert table.time_column == "utc"
    assert table.time[0] == table.time[1]                 # the offset is honoured
    assert np.isnan(table.numeric("a")[1])
    assert_same_table(read_table(write_table(table, tmp_path / f"out{suffix}")), table)


def test_a_lone_nan_column_keeps_its_rows(tmp_path):
    """A row of one empty field is written '""', not as a blank line a reader would skip."""
    table = Table({"x": np.array([1.5, np.nan, 2.5])})
    assert_same_table(read_table(write_table(table, tmp_path / "x.csv")), table)


def test_a_time_named_column_must_hold_times(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("time,a\n0,1\n,2\n")
    with pytest.raises(InputError, match="'time' has 1 empty or non-finite values"):
        read_table(path)
    path.write_text("ts,a\n15.11.2020 00:34:04,1\n")
    with pytest.raises(InputError, match="neither numbers nor ISO 8601 date-times"):
        read_table(path)


def test_csv_is_written_with_a_header_repr_floats_and_empty_nan(tmp_path):
    path = write_table({"a": np.array([0.1, np.nan, 2.0 / 3.0]), "n": np.array([1, 2, 3])},
                       tmp_path / "w.csv")
    assert path.read_text() == "a,n\n0.1,1\n,2\n0.6666666666666666,3\n"


def test_comment_lines_then_a_header_of_its_own(tmp_path):
    path = tmp_path / "c.csv"
    path.write_text("# recorded on the bench\n# second comment\nts,gyro x\n0.5,1\n1.5,2\n")
    table = read_table(path)
    assert table.names == ("ts", "gyro x")
    assert table.time_column == "ts"
    assert table.time.tolist() == [0.5, 1.5]
    assert table.time_text is None


def test_time_column_default_and_explicit(tmp_path):
    path = tmp_path / "n.csv"
    path.write_text("index,clock,x\n1,10.0,0.5\n2,20.0,0.25\n")
    assert read_table(path).time_column is None           # 'index' is not a time name
    table = read_table(path, time_column="clock")
    assert table.time_column == "clock" and table.time.tolist() == [10.0, 20.0]
    assert table.column("index").dtype == np.int64
    with pytest.raises(InputError, match="no time column 'clok'.*did you mean 'clock'"):
        read_table(path, time_column="clok")


def test_a_broken_date_time_is_named_by_row(tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("time,x\n2020-01-01 00:00:00,1\n2020-01-01 00:00:10,2\n"
                    "2020-13-01 00:00:20,3\n2020-01-01 00:00:30,4\n")
    with pytest.raises(InputError, match=r"d\.csv.*data row 3 \('2020-13-01 00:00:20'\)"):
        read_table(path)


def test_missing_column_lists_the_columns(tmp_path):
    table = awkward_table(source="att.csv")
    with pytest.raises(InputError, match=r"att\.csv: no column 'cuont' \(did you mean "
                                         r"'count'\?\); the columns are: 'time', 'x'"):
        table.column("cuont")
    with pytest.raises(InputError, match="'mode' holds text"):
        table.numeric("mode")
    values = table.numeric("count")
    assert values.dtype == np.float64 and not values.flags.writeable


def test_table_refuses_unequal_or_2d_columns():
    with pytest.raises(InputError, match="'b' has 1 values"):
        Table({"a": np.zeros(2), "b": np.zeros(1)})
    with pytest.raises(InputError, match="1-D"):
        Table({"a": np.zeros((2, 2))})


def bad_input(tmp_path, case):
    if case == "missing":
        return tmp_path / "nowhere.csv", "does not exist"
    path = tmp_path / {"empty": "e.csv", "text as parquet": "t.parquet", "ragged": "r.csv",
                       "unknown extension": "x.xlsx", "header only": "h.csv",
                       "no header": "n.csv", "text as ulog": "t.ulg",
                       "text as ccsds": "t.tlm", "binary as csv": "b.csv"}[case]
    content, message = {
        "empty": (b"", "is empty"),
        "text as parquet": (b"a,b\n1,2\n", "not a readable Parquet file"),
        "ragged": (b"a,b,c\n1,2,3\n4,5\n", "ragged rows"),
        "unknown extension": (b"a,b\n1,2\n", "unknown telemetry file type '.xlsx'"),
        "header only": (b"a,b\n", "no data rows"),
        "no header": (b"1.0,2.0\n3.0,4.0\n", "add a header line"),
        "text as ulog": (b"a,b\n1,2\n", "not a readable ULog file"),
        "text as ccsds": (b"a,b\n1,2\n", "not a file of CCSDS space packets"),
        "binary as csv": (b"PAR1\x00\x01\x02", "binary file"),
    }[case]
    path.write_bytes(content)
    return path, message


@pytest.mark.parametrize("case", ["missing", "empty", "text as parquet", "ragged",
                                  "unknown extension", "header only", "no header",
                                  "text as ulog", "text as ccsds", "binary as csv"])
def test_bad_input_names_the_file(tmp_path, case):
    path, message = bad_input(tmp_path, case)
    kwargs = {"packet_definition": tmp_path / "def.csv"} if case == "text as ccsds" else {}
    if kwargs:
        kwargs["packet_definition"].write_text("name,data_type,bit_length\nX,uint,8\n")
    with pytest.raises(InputError, match=message) as caught:
        read_table(path, **kwargs)
    assert str(path) in str(caught.value)
    assert isinstance(caught.value, ValueError)


def test_arguments_of_other_formats_are_refused(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("t,x\n0,1\n")
    with pytest.raises(InputError, match="topics= applies to ULog"):
        read_table(path, topics=["vehicle_attitude"])
    with pytest.raises(InputError, match="packet_definition= applies to CCSDS"):
        read_table(path, packet_definition="defs.csv")


def test_failed_write_leaves_nothing(tmp_path):
    mixed = Table({"m": np.array(["a", 1.5], dtype=object)})
    with pytest.raises(InputError, match="mixes kinds"):
        write_table(mixed, tmp_path / "m.parquet")
    assert os.listdir(tmp_path) == []
    with pytest.raises(InputError, match="use .csv or .parquet"):
        write_table(mixed, tmp_path / "m.json")
