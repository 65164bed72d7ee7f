"""A frame's whole solve as one compiled call (numba): the search over triples
(:func:`~boresight.solve.triples.search_triples`), then the finish's rounds on the
accepted candidate (:func:`~boresight.solve.rounds.finish_rounds`) and the list of
matches with their residuals.

From Python each of those had been a call with its own arguments checked and its
results boxed, and the glue between them (the candidate, the matches, the residuals)
a dozen numpy calls: a hundred microseconds a frame, and several times that when the
code is cold, as it is for a frame fresh from a camera.

The call itself is made light in the same way.  Numba checks the type of every
argument and unboxes it, and boxes every value returned: for the 44 arguments of a
solve (25 arrays, in nested tuples) and its 25 results, about 30 µs when the code is
cold, against 17 for five arrays.  So what is the same frame after frame of a camera
(the catalog's and the plan's arrays and the settings, :func:`solve_table`'s arguments
after the deadline) is packed once per plan (:func:`pack_constants`) into two arrays:
the addresses and shapes of the arrays, and the numbers; :func:`solve_frame` makes
its views of those arrays again (``numba.carray``, no copy) and returns one array
(:mod:`~boresight.solve.outcome`).  The packed arrays must outlive the call:
:class:`Packed` keeps them.  Their views are writeable to numba, but some are the
catalog's read-only memory maps: the compiled solve never writes into them.
"""

import ctypes
import logging

import numba
import numpy as np
from numba.core import cgutils, types
from numba.extending import intrinsic

from boresight.solve import outcome as at
from boresight.solve.clock import clock
from boresight.solve.examine import paper_criterion
from boresight.solve.footprint import centre_cone, frame_view
from boresight.solve.kernels import frame_bins
from boresight.solve.rounds import REACH_FROM, finish_rounds, mutual_pairs
from boresight.solve.triples import FOUND, RAN_OUT, search_triples

log = logging.getLogger(__name__)

GOOD, NOT_FINITE, BAD_SIGMA = 0, 1, 2
"""What :func:`stars_table` found of its input."""

LAYOUT = ("ffffffffiiifffb(I1F1R1R1I1F1R1R1)F2iifiF1(F2I1I1I1f)ifi(F2I1I1I1I1fF2F1F1)"
          "(iiiiiiiii)bfibfibbff(I1J1iJ2F2fi)ff")
""":func:`solve_table`'s arguments after the deadline, as :func:`pack_constants`
takes them and :func:`_unpacked` gives them back: f a float, i an integer, b a bool,
an array by its dtype (F float64, I int64, J int32, and R the pair tiers' rows: H
uint16 or J int32, :func:`~boresight.catalog.pairs.row_type`) and dimensions, a tuple
in parentheses."""

_ARRAY_CODES = {"F": np.dtype(np.float64), "I": np.dtype(np.int64), "J": np.dtype(np.int32),
                "H": np.dtype(np.uint16)}

_ROW_CODES = {"H": np.dtype(np.uint16), "J": np.dtype(np.int32)}
"""The codes the pair tiers' rows (R in :data:`LAYOUT`) may have, and their dtypes."""


class Packed:
    """:func:`pack_constants`' outcome: ``table`` (int64: each array's address and
    shape, three slots an array) and ``values`` (float64: the numbers), with the arrays
    they point into, kept alive while the packing is; ``rows``, an empty array of the
    pair tiers' row type, and ``solver``, the compiled solve that reads them
    (:func:`solver_for`), called ``solver(x, y, sigma, deadline, table, values, out,
    rows)``."""

    __slots__ = ("table", "values", "arrays", "rows", "solver")

    def __init__(self, table, values, arrays, rows):
        self.table, self.values, self.arrays, self.rows = table, values, arrays, rows
        self.solver = solver_for(rows.dtype)


def pack_constants(constants: tuple) -> Packed:
    """Pack :func:`solve_table`'s arguments after the deadline (in its order, tuples
    and all) into two arrays for :func:`solve_frame`; each array is made C-contiguous
    (a copy kept with the packing where it was not).  Raises RuntimeError when they do
    not have the :data:`LAYOUT` that :func:`_unpacked` reads back."""
    arrays, numbers, layout = [], [], []

    def walk(value):
        if isinstance(value, tuple):
            layout.append("(")
            for item in value:
                walk(item)
            layout.append(")")
        elif isinstance(value, np.ndarray):
            code = next((c for c, d in _ARRAY_CODES.items() if value.dtype == d), "?")
            layout.append(f"{code}{value.ndim}")
            arrays.append(np.ascontiguousarray(value))
        else:
            layout.append("b" if isinstance(value, (bool, np.bool_)) else
                          "i" if isinstance(value, (int, np.integer)) else "f")
            numbers.append(float(value))

    walk(tuple(constants))
    found = "".join(layout)[1:-1]
    rows = next((d for c, d in _ROW_CODES.items() if found == LAYOUT.replace("R", c)), None)
    if rows is None:
        raise RuntimeError(f"solve_table's constants have the layout {found}, "
                           f"not {LAYOUT}: pack_constants and _unpacked disagree")
    table = np.zeros(3 * len(arrays), dtype=np.int64)
    for k, array in enumerate(arrays):
        table[3 * k] = array.ctypes.data
        table[3 * k + 1:3 * k + 1 + array.ndim] = array.shape
    return Packed(table, np.array(numbers, dtype=np.float64), tuple(arrays),
                  np.zeros(0, dtype=rows))


@intrinsic
def _pointer(typingctx, address):
    """The int64 ``address`` as a pointer, for ``numba.carray``."""

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return types.voidptr(types.int64), codegen


@numba.njit(inline="always")
def _vector(table, k, dtype):
    """The k-th packed array, one-dimensional."""
    return numba.carray(_pointer(table[3 * k]), table[3 * k + 1], dtype)


@numba.njit(inline="always")
def _matrix(table, k, dtype):
    """The k-th packed array, two-dimensional."""
    return numba.carray(_pointer(table[3 * k]), (table[3 * k + 1], table[3 * k + 2]), dtype)


if numba.config.DISABLE_JIT:  # numba's pure-Python mode (debugging): numpy's views

    def _view(table, k, dtype, shape):
        kind = ctypes.POINTER(np.ctypeslib.as_ctypes_type(np.dtype(dtype)))
        return np.ctypeslib.as_array(ctypes.cast(int(table[3 * k]), kind), shape)

    def _vector(table, k, dtype):  # noqa: F811 (numpy's view where numba's cannot run)
        return _view(table, k, dtype, (int(table[3 * k + 1]),))

    def _matrix(table, k, dtype):  # noqa: F811
        return _view(table, k, dtype, (int(table[3 * k + 1]), int(table[3 * k + 2])))


@numba.njit(cache=True, nogil=True)
def _unpacked(table, c, rows):
    """:func:`pack_constants`' arguments again (:data:`LAYOUT`): views of the arrays,
    and the numbers as floats, integers and bools; the pair tiers' rows of the type of
    ``rows`` (empty)."""
    f8, i8, i4, r = np.float64, np.int64, np.int32, rows.dtype
    tiers = (_vector(table, 0, i8), _vector(table, 1, f8), _vector(table, 2, r),
             _vector(table, 3, r), _vector(table, 4, i8), _vector(table, 5, f8),
             _vector(table, 6, r), _vector(table, 7, r))
    grid = (_matrix(table, 10, f8), _vector(table, 11, i8), _vector(table, 12, i8),
            _vector(table, 13, i8), c[19])
    cone = (_matrix(table, 14, f8), _vector(table, 15, i8), _vector(table, 16, i8),
            _vector(table, 17, i8), _vector(table, 18, i8), c[23], _matrix(table, 19, f8),
            _vector(table, 20, f8), _vector(table, 21, f8))
    cuts = (int(c[24]), int(c[25]), int(c[26]), int(c[27]), int(c[28]), int(c[29]),
            int(c[30]), int(c[31]), int(c[32]))
    patterns = (_vector(table, 22, i8), _vector(table, 23, i4), int(c[43]),
                _matrix(table, 24, i4), _matrix(table, 25, f8), c[44], int(c[45]))
    return (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], int(c[8]), int(c[9]), int(c[10]),
            c[11], c[12], c[13], c[14] != 0, tiers, _matrix(table, 8, f8), int(c[15]),
            int(c[16]), c[17], int(c[18]), _vector(table, 9, f8), grid, int(c[20]), c[21],
            int(c[22]), cone, cuts, c[33] != 0, c[34], int(c[35]), c[36] != 0, c[37],
            int(c[38]), c[39] != 0, c[40] != 0, c[41], c[42], patterns, c[46], c[47])


@numba.njit(cache=True, nogil=True)
def stars_table(x, y, sigma):
    """The star positions as the (N, 2) table the solve reads, and each star's σ (ones
    where ``sigma`` is empty: equal weights), with NOT_FINITE when a position is NaN or
    infinite and BAD_SIGMA when a σ is not positive and finite (GOOD otherwise)."""
    n = x.shape[0]
    xy = np.empty((n, 2))
    weights = np.ones(n) if sigma.shape[0] == 0 else sigma
    code = GOOD
    for k in range(n):
        xy[k, 0], xy[k, 1] = x[k], y[k]
        if not (np.isfinite(x[k]) and np.isfinite(y[k])):
            code = NOT_FINITE
        elif code == GOOD and not (np.isfinite(weights[k]) and weights[k] > 0):
            code = BAD_SIGMA
    return code, xy, weights


@numba.njit(cache=True, nogil=True)
def solve_table(xy, sigma, deadline, focal_px, cx, cy, width, height, tolerance, largest,
                min_side_px, triangle_stars, budget, max_candidates, tier_stars, frames_on_sky,
                step, use_tiers, tiers, bright, quick_stars, parity_only, radius_px,
                quick_first, quick_tails, grid, verify_stars, margin, row_limit, cone, cuts,
                by_probability, threshold, iterations, cheapest_first, small_perimeter, rounds,
                refine_focal, fit_centre, max_centre_sigma, slack, patterns, pattern_side,
                relative):
    """:func:`search_triples` (its arguments, ``sigma`` the stars' σ, ones for equal
    weights, and the ``deadline`` first, the rest what is the same frame after frame of
    a camera, ``relative`` last), then, when a candidate was accepted, ``rounds`` rounds
    of the finish from its R and Φ (the given Φ when ``refine_focal`` is false) with its
    parity.

    Returns the search's outcome (how it ended, triangles, candidates, the best
    verified probability with its R and parity, the seconds of the join and of the
    examination), the accepted candidate's (parity, probability, whether its counts
    meet the paper's rule) and then the finish's: R, Φ, centre, whether Φ and the
    centre were fitted and the refits made, the last fit's JᵀJ, rᵀr and stars (whence
    the parameters' errors, :func:`~boresight.solve.fitting.parameter_errors`, made
    when first read: meaningless when no refit was made), the final counts, the matches
    (7, n: the stars t, ascending, their deep-list rows, their x and y, the predicted
    x and y and the radial residuals, as :mod:`~boresight.solve.outcome` lays them
    out), the residuals' RMS, and the seconds it took.
    """
    # The list T binned once for every matching of the verification, and of the finish
    # when T is every star.
    n_t = min(verify_stars, xy.shape[0])
    bins = frame_bins(np.ascontiguousarray(xy[:n_t]), radius_px)
    (end, triangles, candidates, i0, i1, i2, found, best, best_R, best_parity, joining,
     examining) = search_triples(
        xy, focal_px, cx, cy, width, height, tolerance, relative, largest, min_side_px,
        triangle_stars, budget, max_candidates, tier_stars, frames_on_sky, step, use_tiers,
        tiers, bright, quick_stars, parity_only, radius_px, quick_first, quick_tails, grid,
        verify_stars, margin, row_limit, cone, cuts, by_probability, threshold, iterations,
        deadline, cheapest_first, small_perimeter, slack, patterns, pattern_side, bins)
    search = (end, triangles, candidates, best, best_R, best_parity, joining, examining)
    _, R, parity, phi, probability, counts, deep, deep_e = found[:8]
    candidate = (parity, probability, paper_criterion(counts))
    began = clock()
    if end != FOUND:
        rounds = 0  # the finish below runs on nothing and is not reported
    # The finish starts from the candidate's Φ, where the verification projected the
    # deep list already, or from the given one: its view of the same circle (19).
    start_focal, projected = phi, found[12]
    if not refine_focal and end == FOUND:
        start_focal = focal_px
        deep, deep_e, projected, _ = frame_view(
            *centre_cone(R, float(parity), phi, cx, cy, width, height, margin), R, float(parity),
            focal_px, cx, cy, width, height, slack, row_limit, *cone)
    (R_fit, focal, cx_fit, cy_fit, A, rr, fit_stars, focal_fitted, centre_fitted, refits,
     g_xy, inside, pairs, final_counts) = finish_rounds(
        np.ascontiguousarray(R), start_focal, cx, cy, float(parity), deep_e, deep, xy, sigma,
        radius_px, width, height, rounds, refine_focal, fit_centre, max_centre_sigma,
        iterations, slack, projected,
        bins if n_t == xy.shape[0] else frame_bins(xy, radius_px),
        # The verification matched every star at this camera: the first round's matching.
        (end == FOUND and refine_focal and n_t == xy.shape[0], found[13], found[14]),
        REACH_FROM)
    t, g = mutual_pairs(pairs[2], pairs[3])
    n = t.shape[0]
    # The matches in the outcome's order (solve/outcome.py), for solve_frame to copy whole.
    matches = np.empty((7, n))  # t, deep-list row, x, y, predicted x, predicted y, residual
    squares = 0.0
    for k in range(n):
        x, y = xy[t[k], 0], xy[t[k], 1]
        predicted_x, predicted_y = g_xy[g[k], 0], g_xy[g[k], 1]
        residual = np.hypot(x - predicted_x, y - predicted_y)
        matches[0, k], matches[1, k] = t[k], deep[inside[g[k]]]
        matches[2, k], matches[3, k] = x, y
        matches[4, k], matches[5, k], matches[6, k] = predicted_x, predicted_y, residual
        squares += residual * residual
    rmse = np.sqrt(squares / n) if n else np.nan
    finish = (R_fit, focal, cx_fit, cy_fit, focal_fitted, centre_fitted, refits, A, rr,
              fit_stars, final_counts, matches, rmse, clock() - began)
    return search, candidate, finish


_fit_size = numba.njit(inline="always")(at.fit_size)
""":func:`~boresight.solve.outcome.fit_size`, compiled (the layout has its one definition)."""

VECTOR = "float64[::1]"
"""The compiled solve's star vectors: float64, contiguous, aligned and writeable."""

SOLVE_FRAME = (f"int64({VECTOR}, {VECTOR}, {VECTOR}, float64, int64[::1], {VECTOR}, {VECTOR}, "
               "{rows}[::1])")
""":func:`solve_frame`'s signature, {rows} the pair tiers' row type: any other input is
refused (numba's TypeError, made so by the caller), never compiled anew for seconds."""


@numba.njit(SOLVE_FRAME.format(rows="uint16"), cache=True, nogil=True)
def solve_frame(x, y, sigma, deadline, table, values, out, rows):
    """The stars checked and tabled (:func:`stars_table`; ``sigma`` empty for equal
    weights) and solved (:func:`solve_table`, the ``deadline`` and the constants
    :func:`pack_constants` packed into ``table`` and ``values``), in one call from
    Python: each call from Python costs microseconds, tens of them when the code is
    cold.  The outcome is written into ``out`` (:mod:`~boresight.solve.outcome`; room
    for :func:`~boresight.solve.outcome.size` of the stars: a returned array would
    cost its boxing, two microseconds when cold): :func:`stars_table`'s code and,
    where it is GOOD, :func:`solve_table`'s outcome (else nothing solved: refuse the
    input).  Returns how many values were written, or −1 (nothing written) when
    ``out`` is too short.

    ``rows`` is an empty array of the pair tiers' row type: uint16 here, the bright
    list's rows wherever it has up to 65,536 stars (:func:`solver_for` gives the solve
    of int32 rows)."""
    if out.shape[0] < at.HEAD:
        return -1
    code, xy, weights = stars_table(x, y, sigma)
    if code != GOOD:
        out[:at.HEAD] = 0.0
        out[at.CODE], out[at.END], out[at.BEST], out[at.RMSE] = code, RAN_OUT, np.inf, np.nan
        return at.HEAD
    search, candidate, finish = solve_table(xy, weights, deadline, *_unpacked(table, values, rows))
    end, triangles, candidates, best, best_R, best_parity, joining, examining = search
    (R, focal, cx, cy, focal_fitted, centre_fitted, refits, A, rr, fit_stars, counts, matches,
     rmse, finishing) = finish
    k, n = (A.shape[0] if refits else 0), matches.shape[1]
    fit = _fit_size(k)
    if out.shape[0] < at.HEAD + fit + at.PER_MATCH * n:
        return -1
    out[at.CODE], out[at.END], out[at.TRIANGLES] = code, end, triangles
    out[at.CANDIDATES], out[at.BEST], out[at.BEST_PARITY] = candidates, best, best_parity
    out[at.JOINING], out[at.EXAMINING] = joining, examining
    out[at.PARITY], out[at.PROBABILITY], out[at.PAPER] = candidate
    out[at.FOCAL], out[at.CX], out[at.CY], out[at.FOCAL_FITTED] = focal, cx, cy, focal_fitted
    out[at.CENTRE_FITTED], out[at.REFITS] = centre_fitted, refits
    out[at.RMSE], out[at.FINISHING] = rmse, finishing
    for i in range(3):
        for j in range(3):
            out[at.BEST_R + 3 * i + j], out[at.R + 3 * i + j] = best_R[i, j], R[i, j]
    for i in range(7):
        out[at.COUNTS + i] = counts[i]
    out[at.N_PARAMETERS], out[at.N_MATCHES] = k, n
    if k:
        for i in range(k):
            for j in range(k):
                out[at.HEAD + k * i + j] = A[i, j]
        out[at.HEAD + k * k], out[at.HEAD + k * k + 1] = rr, fit_stars
    for i in range(at.PER_MATCH):
        for j in range(n):
            out[at.HEAD + fit + i * n + j] = matches[i, j]
    return at.HEAD + fit + at.PER_MATCH * n


_SOLVERS = {np.dtype(np.uint16): solve_frame}


def solver_for(rows) -> object:
    """The compiled solve (:func:`solve_frame`) for pair tiers of rows of dtype ``rows``:
    :func:`solve_frame` itself for uint16, and for int32 (a bright list of more than
    65,536 stars) the same function compiled for those, when first asked for."""
    rows = np.dtype(rows)
    if rows not in _SOLVERS:
        log.warning("preparing the solve for a bright list of more than 65,536 stars "
                    "(%s rows): compiled on its first use, for up to a minute, then cached",
                    rows)
        code = getattr(solve_frame, "py_func", solve_frame)  # itself where numba is off
        _SOLVERS[rows] = (code if numba.config.DISABLE_JIT else numba.njit(
            SOLVE_FRAME.format(rows=str(rows)), cache=True, nogil=True)(code))
    return _SOLVERS[rows]
