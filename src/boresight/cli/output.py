"""Writing results to stdout: JSON for machines, aligned tables and CSV for people."""

import csv
import json
import math
import sys

import numpy as np


def print_json(value) -> None:
    """Print ``value`` as indented JSON (numpy scalars and arrays converted)."""
    json.dump(value, sys.stdout, indent=2, default=_to_builtin, allow_nan=False)
    sys.stdout.write("\n")


def print_table(columns: dict[str, list], formats: dict[str, str] | None = None) -> None:
    """Print parallel columns as a space-aligned text table with a header line."""
    formats = formats or {}
    names = list(columns)
    cells = [[_format(v, formats.get(n)) for v in columns[n]] for n in names]
    widths = [max([len(n)] + [len(c) for c in col]) for n, col in zip(names, cells, strict=True)]
    print("  ".join(n.rjust(w) for n, w in zip(names, widths, strict=True)))
    for row in zip(*cells, strict=True):
        print("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)))


def print_csv(columns: dict[str, list]) -> None:
    """Print parallel columns as CSV with a header line."""
    writer = csv.writer(sys.stdout, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows(zip(*columns.values(), strict=True))


def _format(value, spec: str | None) -> str:
    if spec is None:
        return str(value)
    return format(value, spec)


def _to_builtin(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return None if math.isnan(value) else float(value)
    raise TypeError(f"cannot write {type(value).__name__} as JSON")
