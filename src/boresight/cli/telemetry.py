"""``boresight telemetry screen``: telemetry in, flags, clean and restored values out."""

import csv
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from boresight.errors import InputError
from boresight.fileio import atomic_path
from boresight.telemetry.checks import read_checks
from boresight.telemetry.readers import read_table
from boresight.telemetry.screen import screen_columns
from boresight.telemetry.writers import write_table


def register(commands) -> None:
    """Add the ``telemetry`` subcommand and its ``screen`` action."""
    telemetry = commands.add_parser("telemetry", help="screen telemetry by characteristic "
                                    "functions (paper 001)")
    sub = telemetry.add_subparsers(dest="telemetry_command", metavar="ACTION", required=True)
    screen = sub.add_parser(
        "screen", help="flag, invalidate and restore corrupted telemetry samples",
        description="Compute each check's characteristic function over its columns, flag the "
        "times its rule rejects, invalidate the arguments there (only the corrupted one where "
        "the invariants say which) and optionally restore them. Writes OUTDIR/flags.csv, "
        "clean.csv, clean.parquet, restored.csv and summary.json; the input is not modified. "
        "Exit 0 when nothing was rejected, 1 when samples were, 2 on bad input.")
    screen.add_argument("input", metavar="INPUT",
                        help="CSV, Parquet, PX4 ULog (.ulg) or CCSDS packets (.tlm/.bin/.dat)")
    screen.add_argument("--checks", required=True, metavar="CHECKS.toml",
                        help="the [[check]] tables: name, function, arguments, ...")
    screen.add_argument("--out", required=True, metavar="OUTDIR", help="folder for the results")
    screen.add_argument("--restore", action="store_true",
                        help="restore the invalidated values of every check")
    screen.add_argument("--time-column", metavar="NAME", help="the time column (default: "
                        "the first column when it holds times)")
    screen.add_argument("--packet-definition", metavar="DEFS.csv",
                        help="ccsdspy packet definition, for CCSDS input")
    screen.add_argument("--topic", action="append", metavar="TOPIC",
                        help="ULog topic to read (repeat for several)")
    screen.add_argument("--plot", action="store_true",
                        help="also write OUTDIR/<check>.png: the arguments, y(t) and the result")
    screen.add_argument("--block-rows", type=int, metavar="N",
                        help="screen in blocks of N rows, in bounded memory, with the scales "
                        "measured on the first block (CSV and Parquet are then read a block "
                        "at a time; see boresight.telemetry.stream)")
    screen.set_defaults(run=run_screen)


def run_screen(args) -> int:
    """Screen one telemetry file and write the results."""
    checks = read_checks(args.checks)
    if args.restore:
        checks = [replace(c, restore=True) for c in checks]
    if args.block_rows is not None and args.block_rows < 1:
        raise InputError(f"--block-rows {args.block_rows}: give a number of rows ≥ 1, e.g. "
                         "262144")
    if args.block_rows is not None and args.plot:
        raise InputError("--plot draws the whole series, which --block-rows does not keep in "
                         "memory: drop one of them")
    out = _output_folder(args)
    if args.block_rows is not None:
        return _run_in_blocks(args, checks, out)
    table = read_table(args.input, time_column=args.time_column,
                       packet_definition=args.packet_definition, topics=args.topic)
    out.mkdir(parents=True, exist_ok=True)
    time = table.columns[table.time_column] if table.time_column else None
    result = screen_columns(table.columns, checks, time=time)
    _write_flags(out / "flags.csv", table, result)
    write_table({**result.clean}, out / "clean.csv")
    write_table({**result.clean}, out / "clean.parquet")
    _write_restored(out / "restored.csv", result.restored)
    summary = {"input": str(args.input), "checks_file": str(args.checks), **result.summary()}
    with atomic_path(out / "summary.json") as temporary:
        Path(temporary).write_text(json.dumps(summary, indent=2) + "\n")
    if args.plot:
        from boresight.report.telemetry import plot_check

        for check_result in result.results:
            plot_check(check_result, time, out / f"{check_result.check.name}.png")
    return _report(summary, len(result.restored), out)


def _output_folder(args) -> Path:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder; give a folder path")
    input_path = Path(args.input).resolve()
    for name in OUTPUTS:
        if (out / name).resolve() == input_path:
            raise InputError(f"--out {out}: would overwrite the input {args.input}; choose "
                             "another folder")
    return out


OUTPUTS = ("flags.csv", "clean.csv", "clean.parquet", "restored.csv", "summary.json")


def _report(summary: dict, restored: int, out: Path) -> int:
    for name, check in summary["checks"].items():
        rule = (f"filter {check['filter']}" if check["tolerance"] is None
                else f"tolerance {check['tolerance']}")
        print(f"{name}: {check['function']}, {check['flagged']} of {check['samples']} samples "
              f"flagged, {rule}", file=sys.stderr)
    print(f"boresight: {summary['rejected']} of {summary['samples']} samples rejected, "
          f"{restored} values restored; wrote {out}/", file=sys.stderr)
    return 1 if summary["rejected"] else 0


def _run_in_blocks(args, checks, out: Path) -> int:
    """Screen block by block: each block read, screened and written before the next."""
    from boresight.telemetry.blockio import iter_tables
    from boresight.telemetry.readers import Table
    from boresight.telemetry.stream import StreamScreen
    from boresight.telemetry.writers import TableWriter

    settings = {k: v for k, v in (("packet_definition", args.packet_definition),
                                  ("topics", args.topic)) if v is not None}
    pieces = iter_tables(args.input, rows=args.block_rows, time_column=args.time_column,
                         **settings)
    stream = StreamScreen(checks, block_rows=args.block_rows)
    texts = _Rows()  # the time column's text, until its block is written
    restored = 0
    out.mkdir(parents=True, exist_ok=True)
    with (TableWriter(out / "clean.csv") as clean_csv,
          TableWriter(out / "clean.parquet") as clean_parquet,
          atomic_path(out / "flags.csv") as flags_path, open(flags_path, "w", newline="") as
          flags_file, atomic_path(out / "restored.csv") as restored_path,
          open(restored_path, "w", newline="") as restored_file):
        flags = csv.writer(flags_file, lineterminator="\n")
        records = csv.writer(restored_file, lineterminator="\n")
        records.writerow(["row", "column", "old_value", "new_value", "method"])
        time_column = None

        def write(block) -> int:
            rows = len(block.rejected)
            text = texts.take(rows)
            if time_column:
                time = list(text) if text is not None else block.clean[time_column].tolist()
            else:
                time = list(range(block.start, block.start + rows))
            columns = [time] + [block.flags[c.name].astype(int).tolist() for c in checks]
            flags.writerows(zip(*columns, block.rejected.astype(int).tolist(), strict=True))
            table = Table(block.clean, time_column=time_column, time_text=text)
            clean_csv.write(table)
            clean_parquet.write(table)
            for row, column, old, new, method in block.restored:
                records.writerow([row, column, "" if np.isnan(old) else repr(old), repr(new),
                                  method])
            return len(block.restored)

        for k, table in enumerate(pieces):
            if k == 0:
                time_column = table.time_column
                flags.writerow([time_column or "row", *(c.name for c in checks), "rejected"])
            texts.put(table.time_text)
            time = table.columns[time_column] if time_column else None
            for block in stream.feed(table.columns, time):
                restored += write(block)
        for block in stream.close():
            restored += write(block)
    summary = {"input": str(args.input), "checks_file": str(args.checks), **stream.summary()}
    with atomic_path(out / "summary.json") as temporary:
        Path(temporary).write_text(json.dumps(summary, indent=2) + "\n")
    return _report(summary, restored, out)


class _Rows:
    """A queue of rows of one array, taken out in the order put in (None: no array)."""

    def __init__(self):
        self._parts, self._none = [], True

    def put(self, values) -> None:
        if values is not None:
            self._none = False
            self._parts.append(np.asarray(values))

    def take(self, n: int):
        if self._none:
            return None
        joined = np.concatenate(self._parts) if len(self._parts) > 1 else self._parts[0]
        self._parts = [joined[n:]]
        return joined[:n]


def _write_flags(path, table, result) -> None:
    n = len(result.rejected)
    if table.time_column:
        text = getattr(table, "time_text", None)
        time = list(text) if text is not None else table.columns[table.time_column].tolist()
        header = [table.time_column]
    else:
        time, header = list(range(n)), ["row"]
    header += [r.check.name for r in result.results] + ["rejected"]
    columns = [time] + [r.flags.astype(int).tolist() for r in result.results]
    columns.append(result.rejected.astype(int).tolist())
    with atomic_path(path) as temporary, open(temporary, "w", newline="") as stream:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(zip(*columns, strict=True))


def _write_restored(path, restored) -> None:
    with atomic_path(path) as temporary, open(temporary, "w", newline="") as stream:
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(["row", "column", "old_value", "new_value", "method"])
        for row, column, old, new, method in restored:
            writer.writerow([row, column, "" if np.isnan(old) else repr(old), repr(new),
                             method])
