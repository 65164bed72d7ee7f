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
    assert all(methods[(1200, n)] == "interpolation" for n in names)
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
    assert not os.path.exists(tmp_path / "o" / "flags.csv")
