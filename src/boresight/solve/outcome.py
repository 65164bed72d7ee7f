"""Where the compiled solve's outcome, one float64 array
(:func:`boresight.solve.frame.solve_frame`), holds what; read without numba.

Its head: the stars' code (:func:`~boresight.solve.frame.stars_table`); the search's
end, triangles, candidates, best verified probability, its R (9 values, row by row)
and parity, the seconds of the joins and of the examination; the accepted candidate's
parity, probability and paper rule; the finish's R (9), Φ, centre, whether Φ and the
centre were fitted, the refits, the residuals' RMS, its seconds and the 7 counts;
then the number of parameter errors k and of matches n.  From HEAD on: the k errors,
the matched stars t, their deep-list rows, x, y, predicted x, predicted y and
residual (n each, one after the other).
"""

(CODE, END, TRIANGLES, CANDIDATES, BEST, BEST_R, BEST_PARITY, JOINING, EXAMINING, PARITY,
 PROBABILITY, PAPER, R, FOCAL, CX, CY, FOCAL_FITTED, CENTRE_FITTED, REFITS, RMSE, FINISHING,
 COUNTS, N_ERRORS, N_MATCHES, HEAD) = (0, 1, 2, 3, 4, 5, 14, 15, 16, 17, 18, 19, 20, 29, 30,
                                       31, 32, 33, 34, 35, 36, 37, 44, 45, 46)
