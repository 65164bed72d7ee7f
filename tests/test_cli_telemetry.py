"""``boresight telemetry screen`` end to end: a CSV of quaternion telemetry with injected
faults in, flags, clean values, restorations and the summary out."""

import csv
import json
import os

import numpy as np
from scipy.spatial.transform import Rotation

from boresight.cli import main
from boresight.telemetry.readers import read_table


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _telemetry(tmp_path, n=2000):
    rng = np.random.default_rng(1)
    t = np.arange(n) * 0.1
    q = Rotation.from_rotvec(np.column_stack([0.2 * np.sin(t / 30), 0.1 * t / 30,
                                              0.3 * np.cos(t / 50)])).as_quat()
    q += rng.normal(scale=1e-7, size=q.shape)
    bad_component = {100: 0, 700: 2, 1500: 1}
    for row, k in bad_component.items():
        q[row, k] = 0.0 if abs(q[row, k]) > 0.05 else 0.5
    q[1200] = 0.0  # a zeroed record
    path = tmp_path / "attitude.csv"
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["time", "qx", "qy", "qz", "qw"])
        for k in range(n):
            writer.writerow([f"{t[k]:.1f}", *(repr(float(v)) for v in q[k])])
    checks = tmp_path / "checks.toml"
    checks.write_text('[[check]]\nname = "attitude"\nfunction = "quaternion_norm"\n'
                      'arguments = ["qx", "qy", "qz", "qw"]\n')
    return path, checks, bad_component


def test_screen_writes_flags_clean_values_restorations_and_a_summary(tmp_path, capsys):
    path, checks, bad = _telemetry(tmp_path)
    before = path.read_bytes()
    out = tmp_path / "out"
    code, _, err = run(capsys, "telemetry", "screen", path, "--checks", checks, "--out", out,
                       "--restore")
    assert code == 1 and "4 of 2000 samples rejected" in err  # rejected samples: exit 1
    assert path.read_bytes() == before  # the input is read only
    with open(out / "flags.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert list(rows[0]) == ["time", "attitude", "rejected"]
    assert len(rows) == 2000
    assert [k for k, r in enumerate(rows) if r["rejected"] == "1"] == [100, 700, 1200, 1500]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["checks"]["attitude"]["flagged"] == 4
    assert summary["checks"]["attitude"]["filter"] == "window"
    names = ["qx", "qy", "qz", "qw"]
    attributed = summary["checks"]["attitude"]["attributed"]
    assert attributed == {names[k]: 1 for k in bad.values()}
    clean = read_table(out / "clean.csv")
    q = np.column_stack([clean.numeric(n) for n in names])
    assert np.all(np.abs(np.linalg.norm(q, axis=1) - 1) < 1e-5)  # restored, all unit
    with open(out / "restored.csv", newline="") as stream:
        restored = list(csv.DictReader(stream))
    methods = {(int(r["row"]), r["column"]): r["method"] for r in restored}
    for row, k in bad.items():
        assert methods[(row, names[k])] == "quaternion_norm"
    assert all(methods[(1200, n)] == "continuity" for n in names)  # the prediction, unit
    parquet = read_table(out / "clean.parquet")
    assert np.array_equal(parquet.numeric("qw"), clean.numeric("qw"))


def test_screen_without_restore_leaves_invalidated_values_empty(tmp_path, capsys):
    path, checks, bad = _telemetry(tmp_path)
    out = tmp_path / "out"
    code, _, _ = run(capsys, "telemetry", "screen", path, "--checks", checks, "--out", out,
                     "--plot")
    assert code == 1
    assert (out / "attitude.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # the figure
    clean = read_table(out / "clean.csv")
    names = ["qx", "qy", "qz", "qw"]
    for row, k in bad.items():  # only the attributed component is emptied
        assert [np.isnan(clean.numeric(n)[row]) for n in names] == [j == k for j in range(4)]
    assert all(np.isnan(clean.numeric(n)[1200]) for n in names)
    assert (out / "restored.csv").read_text().strip() == "row,column,old_value,new_value,method"


def test_screen_refuses_bad_input_with_exit_code_2(tmp_path, capsys):
    path, checks, _ = _telemetry(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text('[[check]]\nname = "a"\nfunction = "quaternion_norm"\narguments = ["qx"]\n')
    code, _, err = run(capsys, "telemetry", "screen", path, "--checks", bad, "--out",
                       tmp_path / "o")
    assert code == 2 and "takes 4 arguments" in err
    missing = tmp_path / "missing.toml"
    missing.write_text('[[check]]\nname = "a"\nfunction = "sin_cos"\narguments = ["qx", "s"]\n')
    code, _, err = run(capsys, "telemetry", "screen", path, "--checks", missing, "--out",
                       tmp_path / "o")
    assert code == 2 and "'s'" in err
    code, _, err = run(capsys, "telemetry", "screen", tmp_path / "none.csv", "--checks", checks,
                       "--out", tmp_path / "o")
    assert code == 2 and "none.csv" in err
    code, _, err = run(capsys, "telemetry", "screen", path, "--checks", tmp_path / "no.toml",
                       "--out", tmp_path / "o")
    assert code == 2 and "no.toml" in err
    slash = tmp_path / "slash.toml"  # a check's name is also its plot's file name
    slash.write_text('[[check]]\nname = "q/x"\nfunction = "quaternion_norm"\n'
                     'arguments = ["qx", "qy", "qz", "qw"]\n')
    code, _, err = run(capsys, "telemetry", "screen", path, "--checks", slash, "--out",
                       tmp_path / "o", "--plot")
    assert code == 2 and "'q/x'" in err and "slashes" in err
    assert not os.path.exists(tmp_path / "o" / "flags.csv")


def _long_telemetry(tmp_path, n=30_000, dates=False):
    """Quaternions with spikes and a zeroed record every 1,000 rows, some on block edges,
    and a text column; the time as seconds or as ISO date-times."""
    rng = np.random.default_rng(2)
    t = np.arange(n) * 0.1
    q = Rotation.from_euler("zyx", np.column_stack([0.05 * t, 0.3 * np.sin(t / 50),
                                                    0.2 * np.cos(t / 70)])).as_quat()
    q += rng.normal(scale=1e-6, size=q.shape)
    rows = np.concatenate([np.arange(500, n, 1000), np.arange(3999, n, 4000)])
    q[rows, rng.integers(0, 4, len(rows))] += 0.05
    zeroed = [7 * n // 30, 16 * n // 30 + 1]
    q[zeroed] = 0.0
    stamps = (np.datetime64("2026-03-01T00:00:00") + (t * 1000).astype("timedelta64[ms]"))
    path = tmp_path / "long.csv"
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["time", "mode", "qx", "qy", "qz", "qw"])
        for k in range(n):
            when = str(stamps[k]).replace("T", " ") if dates else f"{t[k]:.1f}"
            writer.writerow([when, "fine" if k % 2 else "point", *(repr(float(v)) for v in q[k])])
    checks = tmp_path / "checks.toml"
    checks.write_text('[[check]]\nname = "norm"\nfunction = "quaternion_norm"\n'
                      'arguments = ["qx", "qy", "qz", "qw"]\n\n'
                      '[[check]]\nname = "continuity"\nfunction = "quaternion_continuity"\n'
                      'arguments = ["qx", "qy", "qz", "qw"]\n')
    return path, checks, np.sort(np.concatenate([rows, zeroed]))


def _csv_rows(path):
    with open(path, newline="") as stream:
        return list(csv.reader(stream))


def test_screen_in_blocks_writes_what_the_stream_api_gives(tmp_path, capsys):
    """--block-rows reads, screens and writes 4,000 rows at a time; its files hold what
    StreamScreen gives for the whole file, which differs from one whole screening only
    by the scales (measured on the first block): every fault is flagged either way."""
    from boresight.telemetry.checks import read_checks
    from boresight.telemetry.stream import StreamScreen

    path, checks, faults = _long_telemetry(tmp_path, dates=True)
    before = path.read_bytes()
    blocks_out, whole_out = tmp_path / "blocks", tmp_path / "whole"
    code, _, err = run(capsys, "telemetry", "screen", path, "--checks", checks, "--out",
                       blocks_out, "--restore", "--block-rows", 4000)
    assert code == 1, err
    assert path.read_bytes() == before
    code, _, _ = run(capsys, "telemetry", "screen", path, "--checks", checks, "--out", whole_out,
                     "--restore")
    assert code == 1
    table = read_table(path)
    stream = StreamScreen([c.__class__(**{**c.__dict__, "restore": True})
                           for c in read_checks(checks)], block_rows=4000)
    blocks = [*stream.feed(table.columns, table.time), *stream.close()]
    rejected = np.concatenate([b.rejected for b in blocks])
    flags = _csv_rows(blocks_out / "flags.csv")
    assert flags[0] == ["time", "norm", "continuity", "rejected"]
    assert len(flags) == 30_001
    assert flags[1][0] == _csv_rows(path)[1][0] == "2026-03-01 00:00:00.000"  # as written
    assert np.array_equal(np.array([r[3] for r in flags[1:]]) == "1", rejected)
    assert set(faults) <= set(np.flatnonzero(rejected))
    whole = _csv_rows(whole_out / "flags.csv")
    differ = sum(a[3] != b[3] for a, b in zip(flags[1:], whole[1:], strict=True))
    assert differ <= 0.001 * 30_000
    clean = read_table(blocks_out / "clean.csv")
    assert list(clean.columns) == list(table.columns)
    assert clean.columns["mode"][:2].tolist() == ["point", "fine"]
    for name in ("qx", "qy", "qz", "qw"):
        expected = np.concatenate([b.clean[name] for b in blocks])
        np.testing.assert_array_equal(clean.columns[name], expected)
        np.testing.assert_array_equal(read_table(blocks_out / "clean.parquet").columns[name],
                                      expected)
    restored = _csv_rows(blocks_out / "restored.csv")
    assert len(restored) - 1 == sum(len(b.restored) for b in blocks) > 0
    summary = json.loads((blocks_out / "summary.json").read_text())
    assert summary["samples"] == 30_000 and summary["block_rows"] == 4000
    assert summary["rejected"] == int(rejected.sum())


def test_screen_in_blocks_reads_parquet_and_refuses_what_it_cannot_do(tmp_path, capsys):
    path, checks, _ = _long_telemetry(tmp_path, n=9_000)
    parquet = tmp_path / "long.parquet"
    from boresight.telemetry.writers import write_table

    write_table(read_table(path), parquet)
    out_csv, out_parquet = tmp_path / "a", tmp_path / "b"
    run(capsys, "telemetry", "screen", path, "--checks", checks, "--out", out_csv,
        "--block-rows", 2000)
    run(capsys, "telemetry", "screen", parquet, "--checks", checks, "--out", out_parquet,
        "--block-rows", 2000)
    assert _csv_rows(out_csv / "flags.csv") == _csv_rows(out_parquet / "flags.csv")
    code, _, err = run(capsys, "telemetry", "screen", path, "--checks", checks, "--out",
                       tmp_path / "c", "--block-rows", 2000, "--plot")
    assert code == 2 and "--plot" in err and not (tmp_path / "c").exists()
    code, _, err = run(capsys, "telemetry", "screen", path, "--checks", checks, "--out",
                       tmp_path / "d", "--block-rows", 0)
    assert code == 2 and "--block-rows" in err
