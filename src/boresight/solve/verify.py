"""Verification of a candidate attitude: the paper's counts (20) and a false-match probability.

The paper (§4) predicts where the deep-list stars G fall for a candidate R, matches
them with the frame's stars T within ΔR = N_δ·Δx (20), and counts T0/T1/T2,
G0/G1/G2 and GT; the identification is taken as correct when more than half of
the shorter list is matched.  That rule has no notion of chance: on a frame with
hundreds of noise detections, or a dense field, many matches arise at random.
Boresight also computes how likely the matches are by chance
(:func:`false_match_probability`) and by default accepts only a candidate that
chance explains with probability below a threshold.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MatchCounts:
    """The paper's identification counts of a candidate (§4, after formula (20))."""

    T0: int
    T1: int
    T2: int
    G0: int
    G1: int
    G2: int
    GT: int

    @classmethod
    def of(cls, counts) -> "MatchCounts":
        """The counts of the tuple (T0, T1, T2, G0, G1, G2, GT) of the compiled
        verification, made without the frozen ``__init__``'s seven
        ``object.__setattr__`` (a microsecond of a solve's few tens)."""
        made = object.__new__(cls)
        fields = made.__dict__
        (fields["T0"], fields["T1"], fields["T2"], fields["G0"], fields["G1"], fields["G2"],
         fields["GT"]) = counts
        return made

    @property
    def paper_criterion(self) -> bool:
        """More than half of the shorter list identified (the paper's criterion;
        :func:`~boresight.solve.examine.paper_criterion`, which the compiled
        verification applies)."""
        from boresight.solve.examine import paper_criterion  # numba, imported when needed

        return bool(paper_criterion((self.T0, self.T1, self.T2, self.G0, self.G1, self.G2,
                                     self.GT)))

    def as_dict(self) -> dict[str, int]:
        return {name: int(getattr(self, name)) for name in ("T0", "T1", "T2", "G0", "G1",
                                                           "G2", "GT")}


@dataclass(frozen=True, eq=False)
class Neighbours:
    """The pairs of frame stars t and predicted stars g closer than a radius, found once
    and read by the counts, the mutual matches and the false-match probability
    (:func:`~boresight.solve.kernels.neighbours_within`)."""

    per_t: np.ndarray
    per_g: np.ndarray
    nearest_g: np.ndarray
    nearest_t: np.ndarray
    distance_t: np.ndarray
    brightest_g: np.ndarray

    def counts(self) -> MatchCounts:
        """The paper's T0/T1/T2, G0/G1/G2 and GT (:func:`~boresight.solve.kernels.paper_counts`,
        which the compiled verification and finish use too)."""
        from boresight.solve.kernels import paper_counts  # numba, imported when needed

        return MatchCounts(*(int(n) for n in paper_counts(self.per_t, self.per_g)))

    def mutual(self):
        """Pairs (t, g) that are each other's nearest neighbour: index arrays into the
        two lists and the distances."""
        t = np.flatnonzero(self.nearest_g >= 0)
        t = t[self.nearest_t[self.nearest_g[t]] == t]
        return t, self.nearest_g[t].astype(np.intp), self.distance_t[t]


def neighbours(t_xy: np.ndarray, g_xy: np.ndarray, radius_px: float) -> Neighbours:
    """The pairs of frame and predicted stars closer than ``radius_px``."""
    from boresight.solve.kernels import NO_KEYS, neighbours_within  # numba, when needed

    t_xy = np.ascontiguousarray(t_xy, dtype=np.float64).reshape(-1, 2)
    g_xy = np.ascontiguousarray(g_xy, dtype=np.float64).reshape(-1, 2)
    return Neighbours(*neighbours_within(t_xy, g_xy, float(radius_px), NO_KEYS))


def match_counts(t_xy: np.ndarray, g_xy: np.ndarray, radius_px: float) -> MatchCounts:
    """Count the paper's T0/T1/T2, G0/G1/G2 and GT between two lists of positions."""
    if len(t_xy) == 0 or len(g_xy) == 0:
        return MatchCounts(len(t_xy), 0, 0, len(g_xy), 0, 0, 0)
    return neighbours(t_xy, g_xy, radius_px).counts()


def mutual_matches(t_xy: np.ndarray, g_xy: np.ndarray, radius_px: float):
    """Pairs (t, g) that are each other's nearest neighbour within ``radius_px``.

    Returns index arrays into ``t_xy`` and ``g_xy`` and the distances.
    """
    empty = np.zeros(0, dtype=np.intp)
    if len(t_xy) == 0 or len(g_xy) == 0:
        return empty, empty, np.zeros(0)
    return neighbours(t_xy, g_xy, radius_px).mutual()


BRIGHTEST_CUTS = (8, 16, 32, 64, 128, 256, 512, 1024, 2048)
"""How many of the brightest predicted catalog stars each test looks at."""


def false_match_probability(t_xy: np.ndarray, g_xy: np.ndarray, radius_px: float,
                            area_px2: float, trials: int) -> float:
    """How likely a wrong attitude would match at least as well, by chance.

    Under the null hypothesis (the candidate is wrong) the predicted catalog
    positions are unrelated to the frame's stars, and each of the frame's stars
    falls within ``radius_px`` of one of the first m predicted stars with
    probability ``p = min(1, m·π·radius²/area)``.  The number that do is then at
    most binomial(n, p), and the tail ``P(K ≥ k)`` bounds the chance of the
    observed k.  The stars that made the candidate (its triangle) match by
    construction: leave them out of ``t_xy``.  A catalog star counts once: a frame star
    whose brightest partner is an earlier one's adds nothing (two detections of one
    star are one coincidence under chance, not two).

    Real stars are the bright ones, so the test is run with the first m of the
    predicted stars (``g_xy`` sorted brightest first) for each m in
    :data:`BRIGHTEST_CUTS`, and with the first n of the frame's stars (sorted by
    brightness) for n in the same cuts; the smallest tail times the number of
    tests made, times ``trials`` (the candidates tried before this one, each a
    chance to find a coincidence), is returned, capped at 1 (a Bonferroni bound).
    """
    t_xy, g_xy = np.asarray(t_xy, float), np.asarray(g_xy, float)
    if len(t_xy) == 0 or len(g_xy) == 0:
        return 1.0
    return chance_of_ranks(neighbours(t_xy, g_xy, radius_px).brightest_g, len(g_xy),
                           radius_px, area_px2, trials)


def chance_of_ranks(brightest_g: np.ndarray, n_g: int, radius_px: float, area_px2: float,
                    trials: int) -> float:
    """:func:`false_match_probability` from each frame star's brightest partner (its
    index among the ``n_g`` predicted stars, −1 where none:
    :attr:`Neighbours.brightest_g`).  The tails are binomial
    (:func:`~boresight.solve.kernels.log_binomial_tail`), the loops compiled."""
    from boresight.solve import kernels  # numba, imported when needed

    return float(kernels.chance_of_ranks(np.ascontiguousarray(brightest_g, dtype=np.int64),
                                         int(n_g), float(radius_px), float(area_px2),
                                         int(trials), BRIGHTEST_CUTS))
