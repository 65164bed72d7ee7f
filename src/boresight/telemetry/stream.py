"""Screening a series piece by piece, in bounded memory (paper 001: memory minimal).

Paper 001 asks the screening to need minimal memory and operations.  Every rule
of :mod:`.rules` sets its scale from the whole series (a median, a MAD) and
then decides each sample from that sample alone or from a short window about
it.  So a series too long for memory is screened in blocks:

1. the whole-series statistics (:attr:`~.screen.CheckResult.scales`) are
   measured on the first ``calibration_rows`` rows and then kept for the whole
   stream (the summary reports them);
2. each block of ``block_rows`` rows is screened by
   :func:`~boresight.telemetry.screen.screen_columns` with those scales,
   together with ``margin`` rows on either side, so that every windowed rule,
   the continuity function and the attribution see about each sample what they
   would see in the whole series; the margin rows' own results are dropped.

The result is the same, sample for sample, as
``screen_columns(whole, checks, time, scales=stream.scales)``: the same flags,
invalidations, restored values and records (``tests/test_telemetry_stream.py``
checks it, faults on the block edges included).  The one exception: a value
restored by interpolation inside a run of invalid samples longer than the
margin, near a block's edge, is interpolated from the nearest valid samples the
window holds.  Memory is a few arrays of ``block_rows + 2·margin`` rows,
whatever the length of the series.

Examples
--------
>>> from boresight.telemetry.checks import Check
>>> rng = np.random.default_rng(0)
>>> q = rng.normal(0.0, 1.0, (10_000, 4))
>>> q /= np.linalg.norm(q, axis=1)[:, None]
>>> q[[10, 5_000]] *= 1.01                     # two corrupted samples
>>> columns = {f"q{k}": q[:, k] for k in range(4)}
>>> stream = StreamScreen([Check("norm", "quaternion_norm", ("q0", "q1", "q2", "q3"),
...                              tolerance=1e-6)], block_rows=4096)
>>> blocks = [*stream.feed(columns), *stream.close()]
>>> [int(block.start) for block in blocks]
[0, 4096, 8192]
>>> [int(row) for block in blocks for row in block.start + np.flatnonzero(block.rejected)]
[10, 5000]
"""

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from boresight.errors import InputError
from boresight.telemetry import rules, smooth
from boresight.telemetry.checks import Check
from boresight.telemetry.columns import ScreenedColumns
from boresight.telemetry.restore import PREDICTION_REACH
from boresight.telemetry.screen import screen_columns

__all__ = ["Block", "StreamScreen", "context_rows", "screen_stream"]

DEFAULT_BLOCK_ROWS = 262_144
"""Rows screened at once: a few tens of MB of arrays, ~0.1 s of work."""


@dataclass
class Block:
    """The screening of rows ``start`` to ``start + len(rejected)`` of a stream.

    Attributes
    ----------
    start : int
        Row number (from 0, in the stream's order) of the block's first row.
    flags : dict
        Check name → bool array: the rows that check flagged.
    rejected : numpy.ndarray
        bool: any check flagged the row.
    clean : ScreenedColumns
        A dict of every column: invalidated values NaN, restored values filled
        (a changed column is made when it is first read).
    restored : list of tuple
        (row in the stream, column, old value, new value, method).
    attributed, invalidated : dict
        Check name → {argument: count} over this block's rows.
    """

    start: int
    flags: dict
    rejected: np.ndarray
    clean: ScreenedColumns
    restored: list
    attributed: dict
    invalidated: dict


def context_rows(check: Check) -> int:
    """How many rows on either side of a sample a check reads to decide it (its
    function, its rule's windows, the neighbours its attribution compares)."""
    # A quaternion's prediction, and the two valid samples on either side it is made of.
    prediction = PREDICTION_REACH + 2 if check.function.startswith("quaternion") else 0
    if check.function == "quaternion_continuity":
        # Its ±1 neighbours (±2 where one is lost), the rolling window, the neighbour test.
        return 2 + rules.LOCAL_WINDOW // 2 + 1 + prediction
    if check.function == "quaternion_norm":
        return prediction
    if check.filter == "local":  # the rolling median of the local scale
        return (check.window or rules.LOCAL_WINDOW) // 2 + 1
    if check.filter in ("slow", "signal", "hampel"):
        window = (rules.PRESETS[check.filter].settings["window"]
                  if check.filter in rules.PRESETS else check.window or rules.HAMPEL_WINDOW)
        return rules._noise_window(int(window)) // 2 + 2
    if check.filter == "smooth":  # the rolling median; knots, and their knots, in reach
        return (check.window or smooth.SMOOTH_WINDOW) // 2 + 3 * smooth.SMOOTH_REACH
    if check.filter in ("fast", "difference"):
        return rules.DIFFERENCE_WINDOW // 2 + 2  # the rolling median, a spike's two
    return 1


class StreamScreen:
    """Screen a stream of column pieces in blocks, as the whole series would be screened.

    Parameters
    ----------
    checks : list of Check
        Run in order, as by :func:`~boresight.telemetry.screen.screen_columns`.
    block_rows : int
        Rows screened at once (the results come in blocks of this many rows).
    margin : int, optional
        Rows of context on either side of a block; by default 64 plus twice the
        sum of the checks' :func:`context_rows` (checks read what earlier checks
        left, so their contexts add up).
    calibration_rows : int, optional
        Rows the whole-series statistics are measured on (default ``block_rows``;
        the whole stream when shorter).
    scales : list of dict, optional
        The statistics to use instead (one per check, e.g. the ``scales`` of
        another stream of the same instrument): then nothing is calibrated.
    """

    def __init__(self, checks: list[Check], *, block_rows: int = DEFAULT_BLOCK_ROWS,
                 margin: int | None = None, calibration_rows: int | None = None,
                 scales: list | None = None):
        if not checks:
            raise InputError("no checks given: a checks file needs at least one [[check]]")
        self.checks = list(checks)
        self.block_rows = _positive_int(block_rows, "block_rows")
        self.margin = (64 + 2 * sum(context_rows(c) for c in self.checks) if margin is None
                       else _positive_int(margin, "margin", allow_zero=True))
        self.calibration_rows = (self.block_rows if calibration_rows is None
                                 else _positive_int(calibration_rows, "calibration_rows"))
        if scales is not None and len(scales) != len(self.checks):
            raise InputError(f"scales has {len(scales)} entries for {len(self.checks)} checks")
        self.scales = scales
        self._names: list | None = None
        self._pieces: list[tuple[dict, np.ndarray | None]] = []
        self._buffer: dict = {}
        self._time: np.ndarray | None = None
        self._buffer_start = 0  # stream row of the buffer's first row
        self._rows = 0  # rows received
        self._done = 0  # rows whose results were given out
        self._closed = False
        self._without_time = True
        self._counts = {c.name: 0 for c in self.checks}
        self._attributed = {c.name: {} for c in self.checks}
        self._invalidated = {c.name: {} for c in self.checks}
        self._rejected = 0
        self._methods: dict = {}

    def feed(self, columns: dict, time=None) -> Iterator[Block]:
        """Add the next rows (column name → 1-D array; the same names every time) and
        yield the blocks that are now complete.  Nothing given is modified."""
        if self._closed:
            raise InputError("the stream is closed: make a new StreamScreen")
        piece = {name: np.asarray(values) for name, values in columns.items()}
        lengths = {len(v) for v in piece.values()}
        if len(lengths) != 1:
            raise InputError(f"columns have different lengths {sorted(lengths)}")
        if self._names is None:
            self._names = list(piece)
        elif list(piece) != self._names:
            raise InputError(f"the columns changed from {self._names} to {list(piece)}; "
                             "give every piece the same columns")
        if self._rows and (time is None) != self._without_time:
            raise InputError("give time with every piece or with none")
        self._without_time = time is None
        n = lengths.pop()
        if time is not None:
            time = np.asarray(time, np.float64)
            if time.shape != (n,):
                raise InputError(f"time has shape {time.shape} for a piece of {n} rows; give "
                                 "one time a row")
        self._pieces.append((piece, time))
        self._rows += n
        yield from self._ready(final=False)

    def close(self) -> Iterator[Block]:
        """Yield the blocks of the rows not given out yet; the stream ends."""
        self._closed = True
        yield from self._ready(final=True)

    def summary(self) -> dict:
        """What :meth:`~boresight.telemetry.screen.ScreenResult.summary` says of a whole
        series, for the rows given out so far, with the scales used."""
        checks = {}
        for k, check in enumerate(self.checks):
            tolerance = None if self.scales is None else self.scales[k].get("tolerance")
            if tolerance is not None:
                tolerance = np.asarray(tolerance, dtype=np.float64).ravel().tolist()
                tolerance = tolerance[0] if len(tolerance) == 1 else tolerance
            checks[check.name] = {
                "function": check.function, "arguments": list(check.arguments),
                "samples": self._done, "flagged": self._counts[check.name],
                "filter": check.filter or "window", "tolerance": tolerance,
                "attributed": {a: v for a, v in self._attributed[check.name].items() if v},
                "invalidated": dict(self._invalidated[check.name]),
            }
        return {"samples": self._done, "rejected": self._rejected, "checks": checks,
                "restored": dict(self._methods), "block_rows": self.block_rows,
                "margin": self.margin, "calibration_rows": self.calibration_rows}

    def _ready(self, final: bool) -> Iterator[Block]:
        while self._done < self._rows:
            end = min(self._done + self.block_rows, self._rows)
            if not final:
                needed = self._done + self.block_rows + self.margin
                if self.scales is None:
                    needed = max(needed, self.calibration_rows)
                if self._rows < needed:
                    return
            self._gather()
            if self.scales is None:
                self._calibrate()
            yield self._screen(self._done, end)
            self._done = end
            self._drop_before(self._done - self.margin)

    def _gather(self) -> None:
        """Join the pieces received into the buffer."""
        if not self._pieces:
            return
        parts = ([self._buffer] if self._buffer else []) + [p for p, _ in self._pieces]
        self._buffer = {name: _joined([p[name] for p in parts]) for name in self._names}
        if self._pieces[0][1] is not None:
            times = ([self._time] if self._time is not None else []) + [t for _, t in
                                                                         self._pieces]
            self._time = _joined(times)
        self._pieces = []

    def _calibrate(self) -> None:
        rows = slice(0, min(self.calibration_rows, self._rows) - self._buffer_start)
        columns = {name: values[rows] for name, values in self._buffer.items()}
        time = None if self._time is None else self._time[rows]
        result = screen_columns(columns, self.checks, time=time)
        self.scales = [r.scales for r in result.results]

    def _screen(self, start: int, end: int) -> Block:
        low = max(self._buffer_start, start - self.margin)
        high = min(self._rows, end + self.margin)
        window = slice(low - self._buffer_start, high - self._buffer_start)
        columns = {name: values[window] for name, values in self._buffer.items()}
        time = None if self._time is None else self._time[window]
        result = screen_columns(columns, self.checks, time=time, scales=self.scales)
        core = slice(start - low, end - low)
        flags, attributed, invalidated = {}, {}, {}
        for r in result.results:
            name = r.check.name
            flags[name] = r.flags[core].copy()
            culprit = r.culprit[core] if r.culprit is not None else None
            attributed[name] = {a: int(np.sum(flags[name] & (culprit == k))) if culprit is not
                                None else 0 for k, a in enumerate(r.check.arguments)}
            invalidated[name] = {a: r.invalidated.count(a, core.start, core.stop)
                                 for a in r.invalidated}
            self._counts[name] += int(flags[name].sum())
            for table, new in ((self._attributed, attributed), (self._invalidated, invalidated)):
                for a, v in new[name].items():
                    table[name][a] = table[name].get(a, 0) + v
        rejected = result.rejected[core].copy()
        self._rejected += int(rejected.sum())
        restored = []
        for row, column, old, new, method in result.restored:
            if core.start <= row < core.stop:
                restored.append((row + low, column, old, new, method))
                self._methods[method] = self._methods.get(method, 0) + 1
        clean = result.clean.sliced(core)  # each column made when it is read
        return Block(start, flags, rejected, clean, restored, attributed, invalidated)

    def _drop_before(self, row: int) -> None:
        cut = row - self._buffer_start
        if cut <= 0:
            return
        # Views: the rows are copied once, when the next pieces are joined to them.
        self._buffer = {name: values[cut:] for name, values in self._buffer.items()}
        if self._time is not None:
            self._time = self._time[cut:]
        self._buffer_start = row


def screen_stream(pieces: Iterable, checks: list[Check], **settings) -> Iterator[Block]:
    """Screen an iterable of ``(columns, time)`` pieces (time may be None) block by block.

    ``settings`` are those of :class:`StreamScreen`.  The blocks come in order and
    cover every row once.
    """
    stream = StreamScreen(checks, **settings)
    for columns, time in pieces:
        yield from stream.feed(columns, time)
    yield from stream.close()


def _joined(parts: list) -> np.ndarray:
    """The parts end to end; one part as it is (a view of the caller's array, not a copy)."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _positive_int(value, name: str, allow_zero: bool = False) -> int:
    try:
        ok = not isinstance(value, bool) and int(value) == value
    except (TypeError, ValueError):
        ok = False
    if not ok or int(value) < (0 if allow_zero else 1):
        raise InputError(f"{name} must be a whole number {'≥ 0' if allow_zero else '≥ 1'}; "
                         f"got {value!r}")
    return int(value)
