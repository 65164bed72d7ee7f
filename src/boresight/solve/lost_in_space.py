"""Lost-in-space identification with a known focal length, exactly as paper 000 §4, and beyond.

The paper's algorithm, step by step (the names are the paper's):

1. The frame's stars T, sorted by decreasing brightness Bri, give unit vectors F
   by (7)-(9).  Triples i0 < i1 < i2 of the brightest are taken in turn, the
   brightest first; their sides d01, d02, d12 (13) must be below the pair
   catalog's maximum (10°).
2. D1 holds the catalog pairs (D7.5) whose separation lies within N_σ·Δx of d01,
   D2 those for d02 (14), both orders of each pair counting; D01 is their join on
   the first star (n0, n1, n2); D12 the pairs for d12 (15); D3 the triples of D01
   whose (n1, n2) is in D12 (:func:`~boresight.solve.join.candidate_triangles`).
   Δx is in pixels: the window on the angle is N_σ·Δx/Φ radians.
3. For each triangle of D3, R is built from the two pairs (E0, F0), (E1, F1)
   (:func:`~boresight.solve.attitude.rotation_from_two_pairs`; the paper's R =
   BE·BFᵀ is read as the matrix with f = R·e, see there; for the thousands of
   candidates of a triple the same formula runs compiled in
   :func:`~boresight.solve.kernels.screen_candidates`), checked to be a proper
   rotation, and checked by (16)-(17).  The centre of the frame on the sky (19),
   the deep list G within the circle of diameter W around it (G < G_max), the
   predicted positions (18) inside the frame, matching within ΔR = N_δ·Δx (20),
   and the counts T0 … GT follow (:mod:`boresight.solve.verify`); a triple's
   candidates are screened and verified in one compiled call
   (:func:`~boresight.solve.examine.examine_candidates`).
4. The paper accepts a candidate when more than half of the shorter list is
   matched; triples are tried until one is accepted or they run out.

Beyond the paper:

- parity: a mirrored image (parity −1) turns the triangle's handedness over, so
  the sign of F0·(F1×F2) against E0·(E1×E2) gives each candidate's parity for
  free; the frame's x is mirrored accordingly before R is built;
- the pattern index: for frames up to PATTERN_MAX_DIAGONAL across, each triple of
  the brightest stars with sides up to PATTERN_SIDE of the frame's diagonal is looked
  up first in an index of the triangles of the catalog's locally brightest stars
  (:mod:`boresight.catalog.patterns`, made once per size of frame): D3 restricted to
  those stars, in microseconds instead of a join of two windows of thousands of
  pairs; its candidates are verified as the paper's, and the paper's search runs
  where none is accepted (``pattern_index=False`` skips it);
- magnitude tiers: the frame's brightest stars are mostly among the catalog's
  brightest in the field, so each triple is looked for first in the pairs of the
  catalog's brightest few thousand stars (tens of times fewer pairs, hundreds of
  times fewer D01 combinations), then in larger tiers up to the whole D7.5; a
  triangle already examined in a smaller tier is not examined again, so the
  candidates are the paper's, only in a faster order (:func:`~boresight.solve.triples.tiers_for`);
- each candidate's own focal length: Φ that makes the frame triangle the size of
  the catalog triangle (the given focal length is rarely exact: the
  openstartracker frames' 13,074 px is 0.3 % short, 3 px at their corners), which
  keeps the verification's predictions on the stars;
- a quick test before the full verification: the brightest 20 frame stars outside
  the triangle, turned to the sky by R, must find catalog stars within ΔR, as
  many as chance rarely gives (at least two;
  :func:`~boresight.solve.examine.quick_needed`),
  and the candidates are verified in order of how many do; the right one almost
  always comes first;
- the false-match probability (:func:`~boresight.solve.verify.false_match_probability`),
  by default the acceptance rule: a candidate is reported only when chance
  explains its matches with a probability below ``false_match_threshold``, so
  frames of random dots or taken with another focal length come back "no_match";
- the optimal attitude from all matches, focal length and principal point by
  least squares (:mod:`boresight.solve.refine`), residuals, their RMS, and Δx
  re-estimated from them.
"""

import math
import time
import weakref
from dataclasses import dataclass

import numpy as np
from scipy.special import pdtrc  # pdtrc(k, m) = P(X > k), X ~ Poisson(m)

from boresight.camera import CameraModel
from boresight.catalog.starcatalog import StarCatalog
from boresight.errors import InputError
from boresight.solve import outcome
from boresight.solve.refine import ITERATIONS
from boresight.solve.solution import Solution, solved, stage_times
from boresight.solve.verify import BRIGHTEST_CUTS

CRITERIA = ("probability", "paper")

MAX_FIELD_RAD = math.radians(120.0)
"""The widest field a solve takes, across the frame's diagonal: a pinhole camera's
image (18) of a field near 180° is unbounded, and the mission's widest is 60°."""
TRIANGLE_ORDERS = ("cheapest", "paper")

QUICK_TEST_STARS = 20
"""The quick test looks at the brightest this many frame stars (less the triangle's)."""

QUICK_DEPTH = 5.0
"""The quick test's catalog stars: as many as put this many times its frame stars in a
frame of this size, on the sky's average (:func:`_quick_test_plan`)."""

DEEP_MARGIN = 1.05
"""The deep list G of a candidate is the cone of this many times the frame's diagonal
field (19): the refined centre moves by a fraction of a pixel, and one cone serves the
verification and every round of the finish."""

SMALL_PERIMETER = 0.5
"""In the cheapest-first order, a triangle's perimeter counts as at least this many times
the frame's diagonal (see :func:`~boresight.solve.triples.ordered_triples`): smaller
triangles, whose two-star R is poorer, keep the paper's brightness order among
themselves (0.7 made the joins dearer, with wider windows)."""

QUICK_FIRST = 3
"""The quick test looks at the rest of its stars only when one of the first this many hits."""

FINISH_ROUNDS = 4
"""At most this many rounds of matching and refitting refine an accepted candidate."""

TIER_STARS = 3.0
"""A triple whose faintest star is the frame's k-th brightest is looked for first among
as many of the catalog's brightest stars as put TIER_STARS·k of them in a frame of this
size on the sky's average (see :func:`~boresight.solve.triples.tiers_for`)."""

TIER_STEP = 3.0
"""Each following tier holds this many times more catalog stars, up to the whole list."""

PATTERN_RADIUS = 0.5
"""The pattern stars (:mod:`boresight.catalog.patterns`) are the brightest PATTERN_STARS
within this many of the frame's short sides of themselves."""

PATTERN_STARS = 4

PATTERN_SIDE = 0.6
"""The pattern index lists the triangles whose sides are at most this many of the frame's
diagonals (a quarter of the brightest stars' triples of a frame, a tenth of the
triangles all its sides would have)."""

PATTERN_MAX_DIAGONAL = 0.29
"""The pattern index serves frames whose diagonal field is at most this many radians
(16.6°: PATTERN_SIDE of it is the pair catalog's 10°); wider frames' brightest stars are
the catalog's brightest, which the magnitude tiers find at once."""

MAX_FOCAL_LENGTH_TOLERANCE = 0.05
"""The largest relative uncertainty of the focal length a solve takes: at 5 % a 5° side's
window holds some 300,000 pairs of the pair catalog, a join of those a triple."""

LADDER = 4
"""The pattern index's radii and bin are rounded to powers of 2^(1/LADDER) radians, so
that frames of nearly the same size share one index."""


@dataclass(frozen=True)
class SolveSettings:
    """Parameters of the lost-in-space solve, with the paper's names where it has them.

    Attributes
    ----------
    pixel_error_px : float
        Δx, the error of the star positions in the focal plane, pixels.
    focal_length_tolerance : float
        Beyond the paper: the relative uncertainty ε of the focal length given (0.005
        for 0.5 %).  A side d of a frame triangle is looked for within
        N_σ·Δx/Φ + ε·d of it, so that a focal length a little off still finds its
        large triangles (a 1,100 px side at 0.3 % is 3.3 px off, beyond the paper's
        ±3 px windows); each candidate's own Φ then follows its catalog triangle.
        0 (the default): the paper's windows.  Wider windows give more candidates.
    n_sigma : float
        N_σ of the windows (14)-(15); the paper found N_σ < 5 best.
    n_delta : float
        N_δ of the match radius ΔR = N_δ·Δx (20).
    deep_mag_limit : float, optional
        G_max of the deep list G; the catalog's own limit (G < 10) by default.
    triangle_stars : int
        How many of the brightest stars form triangles: C(triangle_stars, 3) of
        them are tried at most, fainter stars joining in where some of those
        triples cannot be looked up (sides beyond the pair catalog's 10°).
    verify_stars : int
        How many of the brightest stars form the list T of the verification.
    criterion : str
        "probability" (default): accept when the false-match probability is
        below ``false_match_threshold``; "paper": the paper's > 50 % rule.
    false_match_threshold : float
        Largest false-match probability reported as solved.
    parity : int, optional
        +1 or −1 to allow only that parity; both by default.
    refine : bool
        Refine attitude, focal length and principal point from all matches.
    fit_focal_length, fit_principal_point : bool
        What the refinement may change; the principal point is kept only where the
        frame determines it to better than ``max_principal_point_sigma_px``.
    max_principal_point_sigma_px : float
    min_side_px : float
        Triangles with a side shorter than this are skipped (their sides' relative
        error is large and they match many catalog pairs).
    max_candidates : int
        At most this many D3 triangles are examined per triple.
    magnitude_tiers : bool
        Look for each triple first among the catalog's brightest stars, then among
        more and more of them up to the whole bright list (True, the default; the
        same triangles in a faster order), or at once in the whole list, as the
        paper does (False).
    triangle_order : str
        The order the triples of the brightest ``triangle_stars`` are tried in:
        "cheapest" (default), by what looking one up costs (the pairs of its first
        magnitude tier, squared, times its perimeter, counted as at least
        SMALL_PERIMETER of the frame's diagonal: the frame's brightest triple when
        the catalog's tiers serve it, and otherwise the brightest of the smaller
        triangles, which also a focal length a little off leaves inside the
        windows); "paper": i0 < i1 < i2 by brightness, i2 first.
    pattern_index : bool
        Beyond the paper: look the brightest stars' triples up first in a triangle
        index of the catalog's locally brightest stars made for this size of frame
        (:mod:`boresight.catalog.patterns`; True, the default, for frames up to
        PATTERN_MAX_DIAGONAL across), then, where none is accepted, by the paper's
        join; False: the paper's join only.
    timeout_s : float, optional
        Give up ("timeout") after this long.
    """

    pixel_error_px: float = 1.0
    focal_length_tolerance: float = 0.0
    n_sigma: float = 3.0
    n_delta: float = 3.0
    deep_mag_limit: float | None = None
    triangle_stars: int = 10
    verify_stars: int = 100
    criterion: str = "probability"
    false_match_threshold: float = 1e-6
    parity: int | None = None
    refine: bool = True
    fit_focal_length: bool = True
    fit_principal_point: bool = False
    max_principal_point_sigma_px: float = 0.1
    min_side_px: float = 10.0
    max_candidates: int = 100_000
    magnitude_tiers: bool = True
    triangle_order: str = "cheapest"
    pattern_index: bool = True
    timeout_s: float | None = None

    def __post_init__(self):
        for name in ("pixel_error_px", "n_sigma", "n_delta", "min_side_px",
                     "max_principal_point_sigma_px"):
            value = getattr(self, name)
            if not (isinstance(value, int | float | np.number) and math.isfinite(value)
                    and value > 0):
                raise InputError(f"{name}={value!r} must be a positive number")
        if self.criterion not in CRITERIA:
            raise InputError(f"criterion={self.criterion!r} must be one of {CRITERIA}")
        if self.triangle_order not in TRIANGLE_ORDERS:
            raise InputError(f"triangle_order={self.triangle_order!r} must be one of "
                             f"{TRIANGLE_ORDERS}")
        if self.parity not in (None, 1, -1):
            raise InputError(f"parity={self.parity!r} must be +1, -1 or None (both)")
        for name, least in (("triangle_stars", 3), ("verify_stars", 3), ("max_candidates", 1)):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, int | np.integer)
                    or value < least):
                raise InputError(f"{name}={value!r} must be a whole number of at least {least}")
        if self.timeout_s is not None and not (
                isinstance(self.timeout_s, int | float | np.number) and self.timeout_s > 0):
            raise InputError(f"timeout_s={self.timeout_s!r} must be a positive number of "
                             "seconds, or None for none")
        if self.deep_mag_limit is not None and not (
                isinstance(self.deep_mag_limit, int | float | np.number)
                and math.isfinite(self.deep_mag_limit)):
            raise InputError(f"deep_mag_limit={self.deep_mag_limit!r} must be a finite G "
                             "magnitude, or None for the catalog's own limit")
        if not (isinstance(self.focal_length_tolerance, int | float | np.number)
                and 0 <= self.focal_length_tolerance <= MAX_FOCAL_LENGTH_TOLERANCE):
            raise InputError(f"focal_length_tolerance={self.focal_length_tolerance!r} must "
                             f"lie in [0, {MAX_FOCAL_LENGTH_TOLERANCE}] (a fraction: 0.005 "
                             "for 0.5 %); windows wider still would join most of the pair catalog")
        if not (0 < self.false_match_threshold < 1):
            raise InputError(f"false_match_threshold={self.false_match_threshold!r} must lie "
                             "in (0, 1)")


DEFAULT_SETTINGS = SolveSettings()
"""What a solve uses when given no settings (made once: a solve takes a fraction of a
millisecond, and checking the settings anew each time was a tenth of it)."""


def solve_lost_in_space(x, y, width: int, height: int, focal_length_px: float, catalog, *,
                        settings: SolveSettings | None = None,
                        principal_point_px=None, position_sigma_px=None) -> Solution:
    """Identify a frame's stars and find the attitude, knowing the focal length.

    Parameters
    ----------
    x, y : array_like
        Star positions, pixels ((0, 0) the centre of the first pixel), sorted by
        decreasing brightness.
    width, height : int
        Frame size N_X, N_Y.
    focal_length_px : float
        Φ, pixels.
    catalog : StarCatalog
        From :func:`~boresight.catalog.load_catalog`.
    settings : SolveSettings, optional
    principal_point_px : (float, float), optional
        Default the frame centre (4).
    position_sigma_px : array_like, optional
        One-sigma error of each position per axis, pixels
        (:meth:`~boresight.frames.detect.StarList.position_sigma_px`): the final
        refinement weights each star by 1/σ², so that faint stars, and noise
        peaks that fall near a catalog star by chance, count for little.  All
        stars weigh the same when not given.  The identification does not use it.

    Returns
    -------
    Solution
    """
    started = time.perf_counter()
    frame, _ = _compiled()

    settings = settings or DEFAULT_SETTINGS
    # Vectors go to the compiled solve as they are; one it refuses (another dtype,
    # strided, read-only) is made a plain float64 vector there (_solve).
    if not (type(x) is np.ndarray and x.ndim == 1):
        x = _vector(x, "star positions")
    if not (type(y) is np.ndarray and y.ndim == 1):
        y = _vector(y, "star positions")
    if len(x) != len(y):
        raise InputError(f"x and y have different lengths ({len(x)} and {len(y)})")
    if position_sigma_px is None:
        sigma = _NO_SIGMA
    else:
        sigma = position_sigma_px
        if not (type(sigma) is np.ndarray and sigma.ndim == 1):
            sigma = _vector(sigma, "position_sigma_px")
        if len(sigma) != len(x):
            raise InputError(f"position_sigma_px has {len(sigma)} values for {len(x)} stars")
    if len(x) < 3:
        x, y, sigma = _plain(x, y, sigma)
        _refuse_bad(frame.stars_table(x, y, sigma)[0])
        CameraModel(float(focal_length_px), width, height, principal_point_px)
        return Solution("too_few_stars", timing_ms=stage_times(0.0, 0.0, 0.0, started))
    camera, plan = _plan(catalog, (focal_length_px, width, height, principal_point_px),
                         settings, len(x))
    return _solve(x, y, sigma, camera, plan, settings, started)


def _refuse_bad(checked: int) -> None:
    """The InputError of :func:`~boresight.solve.frame.stars_table`'s code, if not GOOD."""
    frame, _ = _compiled()
    if checked == frame.NOT_FINITE:
        raise InputError("star positions must be finite (a NaN or inf was given)")
    if checked == frame.BAD_SIGMA:
        raise InputError("position_sigma_px must be positive and finite")


@dataclass(frozen=True, eq=False)
class _Plan:
    """What a solve needs from the catalog, the camera and the settings alone, made once
    for each such combination and kept (:func:`_plan`): the windows, the quick test's
    magnitude limit and chance hits, the grids and tiers the compiled loop reads."""

    tolerance: float
    """The half-width of the windows (14)-(15): N_σ·Δx/Φ, radians."""
    radius_px: float
    """ΔR = N_δ·Δx (20), pixels."""
    largest: float
    """The longest side a triple may have: the pair catalog's reach less the window."""
    mag_limit: float
    frames_on_sky: float
    """How many frames of this size cover the sky."""
    quick_stars: int
    budget: int
    """C(triangle_stars, 3): the triangles tried at most."""
    quick_mag: float
    quick_expected: float
    quick_tails: np.ndarray
    """P(X > k), X ~ Poisson(quick_expected), for every k a quick test can need."""
    grid: tuple
    """The quick test's near grid (:meth:`~boresight.catalog.neargrid.NearGrid.arrays`)."""
    cone: tuple
    """The deep list's cone grid (its arrays and its cells' geometry)."""
    deep_rows: int
    """The deep list G: the catalog's rows below this (G < mag_limit)."""
    patterns: tuple
    """The pattern index's arrays (:meth:`~boresight.catalog.patterns.PatternIndex.arrays`;
    an empty index's without one)."""
    pattern_side: float
    """The longest side a triple looked up in the pattern index may have (0 without one)."""
    tiers: tuple
    """The pair catalog's magnitude tiers (:meth:`~boresight.catalog.pairs.PairTiers.arrays`)."""
    packed: object
    """The compiled solve's arguments after the stars and the deadline
    (:func:`_constant_arguments`), packed (:func:`~boresight.solve.frame.pack_constants`)."""


_PLANS = weakref.WeakKeyDictionary()
"""Per catalog, the plans made (at most PLANS_KEPT): a control centre solves frame after
frame of the same camera."""

PLANS_KEPT = 16


def _plan(catalog, given: tuple, settings: SolveSettings, stars: int):
    """The camera of ``given`` (focal length, width, height, principal point) and the
    :class:`_Plan` of a frame of ``stars`` stars from it (kept per catalog).  Frame after
    frame of one camera, the last ones again without checking the camera anew or
    hashing the settings."""
    global _LAST
    quick_stars = min(max(settings.triangle_stars, QUICK_TEST_STARS), stars)
    last, centre = _LAST, given[3]
    if (last is not None and last[2] is settings and last[3] == quick_stars
            and (centre is None or type(centre) is tuple) and last[1] == given
            and last[0]() is catalog):
        return last[4], last[5]
    if not isinstance(catalog, StarCatalog):
        raise InputError(f"catalog={type(catalog).__name__}: give the StarCatalog of "
                         "boresight.api.load_catalog()")
    kept = _PLANS.get(catalog)
    if kept is None:
        kept = _PLANS.setdefault(catalog, {})
    camera = CameraModel(float(given[0]), given[1], given[2], centre)
    half_diagonal = math.atan(math.hypot(camera.width, camera.height) / 2
                              / camera.focal_length_px)
    if 2 * half_diagonal > MAX_FIELD_RAD:
        field = math.degrees(2 * half_diagonal)
        raise InputError(f"focal_length_px={camera.focal_length_px!r} with a {camera.width}x"
                         f"{camera.height} frame is a field of {field:.0f}° across the "
                         f"diagonal; the solve takes pinhole fields up to "
                         f"{math.degrees(MAX_FIELD_RAD):.0f}° (is the focal length in pixels?)")
    key = (camera, settings, quick_stars)
    plan = kept.get(key)
    if plan is None:
        if len(kept) >= PLANS_KEPT:
            kept.clear()
        plan = kept[key] = _make_plan(catalog, camera, settings, quick_stars)
    _LAST = (weakref.ref(catalog), given, settings, quick_stars, camera, plan)
    return camera, plan


_LAST = None
"""What :func:`_plan` gave last: a weak reference to the catalog, what it was given,
the settings (the same object), the quick-test stars, the camera and the plan (whose
arrays it keeps until another camera's plan is made, even if the catalog goes)."""


def _make_plan(catalog, camera, settings, quick_stars) -> _Plan:
    mag_limit = (catalog.info.deep_mag_limit if settings.deep_mag_limit is None
                 else settings.deep_mag_limit)
    tolerance = settings.n_sigma * settings.pixel_error_px / camera.focal_length_px
    radius_px = settings.n_delta * settings.pixel_error_px
    frames_on_sky = 4 * np.pi * camera.focal_length_px**2 / (camera.width * camera.height)
    quick_mag, quick_expected = _quick_test_plan(catalog, camera, radius_px, mag_limit,
                                                 quick_stars, frames_on_sky)
    fields = dict(
        tolerance=tolerance, radius_px=radius_px,
        # the longest side whose window (widened by ε·d) stays within the pair catalog
        largest=((catalog.info.max_separation_rad - tolerance)
                 / (1 + settings.focal_length_tolerance)),
        mag_limit=mag_limit,
        frames_on_sky=frames_on_sky, quick_stars=quick_stars,
        budget=math.comb(min(settings.triangle_stars, quick_stars), 3),
        quick_mag=quick_mag, quick_expected=quick_expected,
        # The stars a quick test looks at: at most quick_stars less the triangle's three.
        quick_tails=pdtrc(np.arange(1, quick_stars + 1), quick_expected),
        # The grid serves a candidate's ΔR/Φ up to 1.5 ΔR/f (kernels.screen_candidates
        # looks no farther): a Φ below f/1.5 is a wrong candidate's (Φ ≥ 0.77 f with the
        # default sides of 10 px or more and window of 3 px).
        grid=catalog.near_grid(1.5 * radius_px / camera.focal_length_px, quick_mag).arrays(),
        cone=catalog.cone_grid().footprint_arrays(),
        deep_rows=catalog.count_brighter(mag_limit),
        **_pattern_plan(catalog, camera, settings, tolerance),
        tiers=catalog.pair_tiers(TIER_STEP).arrays())
    frame, _ = _compiled()
    return _Plan(**fields, packed=frame.pack_constants(
        _constant_arguments(catalog, camera, settings, **fields)))


def _constant_arguments(catalog, camera, settings, *, tolerance, radius_px, largest, budget,
                        frames_on_sky, quick_stars, quick_tails, grid, deep_rows, cone, tiers,
                        patterns, pattern_side, **_) -> tuple:
    """:func:`~boresight.solve.frame.solve_frame`'s arguments after the stars and the
    deadline: those of the catalog, the camera and the settings."""
    cx, cy = map(float, camera.principal_point_px)
    return (
        camera.focal_length_px, cx, cy, float(camera.width), float(camera.height), tolerance,
        largest, settings.min_side_px, settings.triangle_stars, budget,
        settings.max_candidates, TIER_STARS, frames_on_sky, TIER_STEP,
        settings.magnitude_tiers, tiers, catalog.bright.vectors, quick_stars,
        settings.parity or 0, radius_px, QUICK_FIRST, quick_tails, grid, settings.verify_stars,
        DEEP_MARGIN, deep_rows, cone, BRIGHTEST_CUTS, settings.criterion == "probability",
        settings.false_match_threshold, ITERATIONS, settings.triangle_order == "cheapest",
        SMALL_PERIMETER * math.hypot(camera.width, camera.height) / camera.focal_length_px,
        FINISH_ROUNDS if settings.refine else 0, settings.refine and settings.fit_focal_length,
        settings.fit_principal_point, settings.max_principal_point_sigma_px,
        2.0 * radius_px + 0.01 * max(camera.width, camera.height), patterns, pattern_side,
        settings.focal_length_tolerance)


def _pattern_plan(catalog, camera, settings, tolerance) -> dict:
    """The pattern index of frames of this size (:mod:`boresight.catalog.patterns`), and
    the longest side a triple looked up in it may have: its radius, largest side and
    bin (at least twice the windows' half-width, so that a window spans two bins at
    most; more with a ``focal_length_tolerance``) on the ladder of LADDER steps an
    octave.  None (an empty index and 0) when the settings ask for the paper's join only
    or the frame is wider than PATTERN_MAX_DIAGONAL."""
    wx, wy, diagonal = camera.fov_rad()
    reach = catalog.info.max_separation_rad
    if not settings.pattern_index or diagonal > PATTERN_MAX_DIAGONAL:
        return {"patterns": _NO_PATTERNS, "pattern_side": 0.0}
    radius = min(_on_ladder(PATTERN_RADIUS * min(wx, wy), math.floor), reach)
    side = _on_ladder(PATTERN_SIDE * diagonal, math.ceil)
    if side > reach:
        side = _on_ladder(reach, math.floor)
    index = catalog.pattern_index(radius, PATTERN_STARS, side,
                                  min(_on_ladder(2 * tolerance, math.ceil), side))
    return {"patterns": index.arrays(),
            "pattern_side": (side - tolerance) / (1 + settings.focal_length_tolerance)}


def _on_ladder(value: float, rounding) -> float:
    """``value`` rounded (``math.floor`` or ``math.ceil``) to a power of 2^(1/LADDER)."""
    return 2.0 ** (rounding(math.log2(value) * LADDER) / LADDER)


def _quick_test_plan(catalog, camera, radius_px, mag_limit, quick_stars, frames_on_sky):
    """The magnitude limit of the quick test and the hits expected by chance.

    A hit by chance happens with probability p = (sky density of the stars looked at)
    ·π·ΔR²; the test looks only at stars bright enough that p ≤ 5 % (the sky's
    average density, from the catalog's own counts), and no fainter than puts
    QUICK_DEPTH times its frame stars in a frame of this size on the sky's average:
    the frame's brightest stars are among those, and the fewer stars looked at, the
    fewer chance hits.
    """
    others = max(quick_stars - 3, 0)
    spot_sr = np.pi * (radius_px / camera.focal_length_px) ** 2
    magnitudes = catalog.stars.g_mag
    brighter = catalog.count_brighter(mag_limit)
    allowed = int(min(brighter, 0.05 * 4 * np.pi / spot_sr,
                      QUICK_DEPTH * quick_stars * frames_on_sky))
    quick_mag = float(magnitudes[allowed - 1]) + 1e-6 if allowed > 0 else 0.0
    expected = others * allowed / (4 * np.pi) * spot_sr
    return min(quick_mag, mag_limit), expected


def _solve(x, y, sigma, camera, plan, settings, started) -> Solution:
    """Steps 1-4 of the module docstring and the finish, in one compiled call
    (:func:`~boresight.solve.frame.solve_frame`), and the Solution.

    The search: triples i0 < i1 < i2 in the paper's order, the brightest first,
    until one is accepted or the stars or the budget run out.  The budget is the
    number of triples of the brightest ``triangle_stars`` stars, C(triangle_stars, 3)
    triangles tried.  Where some of their triples cannot be looked up (a side beyond
    the pair catalog's 10°, or shorter than ``min_side_px``: the brightest stars of a
    40° field are mostly more than 10° apart), fainter stars go on forming triples
    until that many were tried, as the paper goes on "until the stars run out"; so no
    frame is given up untried, and none costs more than one whose triples are all
    usable.  Each triple is looked for in magnitude tiers (see the module docstring):
    first among as many of the catalog's brightest stars as put TIER_STARS·k of them
    in a frame of this size on the sky's average (k the rank of the triple's faintest
    star), then in tiers TIER_STEP times larger up to the whole bright list.

    The finish refines the accepted candidate on all matches.  Each round matches the
    frame's stars with the deep list G (mutual nearest within ΔR) and refits on those
    matches: Wahba's attitude in the first round, then Gauss-Newton on attitude and
    focal length, refitted once without the matches beyond 3 robust σ (4.4σ of
    Gaussian errors: see :func:`~boresight.solve.rounds.finish_rounds`); the rounds
    stop when the matches no longer change.  Both are weighted by 1/σ² (``sigma``,
    ones when the stars' σ are not given), and the σ are in units of each star's own
    σ.  The refined centre moves by a
    fraction of a pixel: the verification's cone serves every round (DEEP_MARGIN).
    """
    _, triples = _compiled()
    limit = settings.timeout_s
    out = np.empty(outcome.size(len(x)))
    packed = plan.packed
    deadline = np.inf if limit is None else started + limit
    try:
        written = packed.solver(x, y, sigma, deadline, packed.table, packed.values, out,
                                packed.rows)
    except TypeError:  # not a float64 vector, contiguous and writeable: made one
        x, y, sigma = _plain(x, y, sigma)
        written = packed.solver(x, y, sigma, deadline, packed.table, packed.values, out,
                                packed.rows)
    if written < 0:
        raise RuntimeError("the compiled solve's outcome did not fit outcome.size()")
    if out[outcome.CODE]:
        _refuse_bad(int(out[outcome.CODE]))
    if out[outcome.END] != triples.FOUND:
        head = out[:outcome.HEAD].tolist()
        best = head[outcome.BEST]
        best = {} if not math.isfinite(best) else {
            "false_match_probability": best,
            "camera_from_icrs": out[outcome.BEST_R:outcome.BEST_R + 9].reshape(3, 3),
            "parity": int(head[outcome.BEST_PARITY])}
        return Solution("timeout" if head[outcome.END] == triples.TIMED_OUT else "no_match",
                        triangles=int(head[outcome.TRIANGLES]),
                        candidates=int(head[outcome.CANDIDATES]),
                        timing_ms=stage_times(head[outcome.JOINING], head[outcome.EXAMINING],
                                              0.0, started),
                        best_candidate=best)
    return solved(camera, out, started)


def _compiled():
    """The compiled solve's modules (numba, imported when first needed):
    :mod:`~boresight.solve.frame` and :mod:`~boresight.solve.triples`."""
    global _COMPILED
    if _COMPILED is None:
        from boresight.solve import frame, triples

        _COMPILED = frame, triples
    return _COMPILED


_COMPILED = None

_NO_PATTERNS = (np.zeros(0, dtype=np.int64), np.zeros(2, dtype=np.int32), 0,
                np.zeros((0, 3), dtype=np.int32), np.zeros((0, 3)), 1.0, 2)
"""An empty pattern index's arrays (its look-ups are never made)."""


_FLOAT64 = np.dtype(np.float64)


_NO_SIGMA = np.zeros(0)
"""The σ of stars that weigh the same: none (the compiled solve never writes into it)."""


def _plain(x, y, sigma) -> tuple:
    """The star positions and their σ as :func:`_vector` makes them."""
    return (_vector(x, "star positions"), _vector(y, "star positions"),
            _vector(sigma, "position_sigma_px"))


def _vector(values, name: str) -> np.ndarray:
    """``values`` as a 1-D, contiguous, aligned, writeable float64 array (itself when it
    is one already): the one kind of array the compiled solve takes
    (:data:`~boresight.solve.frame.SOLVE_FRAME`)."""
    # (flags.carray: C-contiguous, aligned and writeable, in one look-up; a float64
    # dtype of the machine's byte order is numpy's one instance of it.)
    if (type(values) is np.ndarray and values.dtype is _FLOAT64 and values.ndim == 1
            and values.flags.carray):
        return values
    try:
        vector = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InputError(f"{name} must be numbers: {error}") from None
    if vector.ndim > 1 and sum(size > 1 for size in vector.shape) > 1:
        raise InputError(f"{name} must be one value a star; got an array of shape "
                         f"{vector.shape} (x and y are given apart)")
    vector = vector.ravel()
    return vector if vector.flags.carray else vector.copy()
