"""Where the compiled solve's outcome, one float64 array
(:func:`boresight.solve.frame.solve_frame`), holds what; read without numba.

Its head: the stars' code (:func:`~boresight.solve.frame.stars_table`); the search's
end, triangles, candidates, best verified probability, its R (9 values, row by row)
and parity, the seconds of the joins and of the examination; the accepted candidate's
parity, probability and paper rule; the finish's R (9), Φ, centre, whether Φ and the
centre were fitted, the refits, the residuals' RMS, its seconds and the 7 counts;
then the number of fitted parameters k (0 when no refit was made) and of matches n.
From HEAD on: the last fit's JᵀJ (k×k, row by row), its rᵀr and its number of stars
(whence the parameters' errors, :func:`~boresight.solve.fitting.parameter_errors`,
when they are first read), then the matched stars t, their deep-list rows, x, y,
predicted x, predicted y and residual (n each, one after the other).
"""

from itertools import accumulate

_SIZES = (("CODE", 1), ("END", 1), ("TRIANGLES", 1), ("CANDIDATES", 1), ("BEST", 1),
          ("BEST_R", 9), ("BEST_PARITY", 1), ("JOINING", 1), ("EXAMINING", 1), ("PARITY", 1),
          ("PROBABILITY", 1), ("PAPER", 1), ("R", 9), ("FOCAL", 1), ("CX", 1), ("CY", 1),
          ("FOCAL_FITTED", 1), ("CENTRE_FITTED", 1), ("REFITS", 1), ("RMSE", 1),
          ("FINISHING", 1), ("COUNTS", 7), ("N_PARAMETERS", 1), ("N_MATCHES", 1))
"""The head's places in order, with how many values each takes."""

(CODE, END, TRIANGLES, CANDIDATES, BEST, BEST_R, BEST_PARITY, JOINING, EXAMINING, PARITY,
 PROBABILITY, PAPER, R, FOCAL, CX, CY, FOCAL_FITTED, CENTRE_FITTED, REFITS, RMSE, FINISHING,
 COUNTS, N_PARAMETERS, N_MATCHES, HEAD) = accumulate((size for _, size in _SIZES), initial=0)

PER_MATCH = 7
"""The values a match takes after the fit: its star t, deep-list row, x, y, predicted x,
predicted y and residual."""

MOST_PARAMETERS = 6
"""The parameters fitted at most: the attitude's three, Φ and the principal point's two."""


def fit_size(parameters: int) -> int:
    """The values the last fit takes (JᵀJ, rᵀr and its stars) where ``parameters`` were
    fitted; nothing where none was."""
    return parameters * parameters + 2 if parameters else 0


def size(stars: int) -> int:
    """The room an outcome of ``stars`` stars may take: the head, the largest fit and
    PER_MATCH values a match, each star matched at most once."""
    return HEAD + fit_size(MOST_PARAMETERS) + PER_MATCH * stars
