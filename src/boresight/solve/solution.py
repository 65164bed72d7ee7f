"""The outcome of a lost-in-space solve (:mod:`boresight.solve.lost_in_space`): the
:class:`Solution`, and for a solved frame the compiled call's arrays its camera,
counts, matches, σ and times are made from when first read (:class:`Fitted`).
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np

from boresight.camera import CameraModel
from boresight.geometry import pointing_from_camera
from boresight.solve import outcome
from boresight.solve.refine import sigma_dict
from boresight.solve.verify import MatchCounts

LAZY_FIELDS = frozenset(("camera", "camera_from_icrs", "stats", "matches", "rmse_px",
                         "delta_x_px", "false_match_probability", "sigma", "triangles",
                         "candidates", "timing_ms", "paper_criterion", "best_candidate"))
"""The fields of a solved frame's :class:`Solution` made when first read: all but
``status``."""


@dataclass(frozen=True, eq=False)
class Solution:
    """The outcome of a solve.

    Attributes
    ----------
    status : str
        "solved", or why not: "no_match", "too_few_stars", "timeout".
    camera : CameraModel or None
        The camera as solved (focal length, principal point, parity).
    camera_from_icrs : numpy.ndarray or None
        R, ``f = R·e``.
    stats : MatchCounts or None
        The paper's counts at the final attitude, T being every star given.
    matches : dict
        Per matched star: ``star`` (index into the input list), ``row`` (deep-list
        row), ``x``, ``y``, ``predicted_x``, ``predicted_y``, ``residual_px``.
    rmse_px : float
        RMS of the match residuals (radial), pixels.
    delta_x_px : float
        Δx re-estimated from the residuals: their RMS per axis.
    false_match_probability : float
    sigma : dict
        One-sigma uncertainties of the refined parameters.
    triangles : int
        Triples of frame stars tried.
    candidates : int
        D3 triangles examined.
    timing_ms : dict
        Time per stage and in all.
    paper_criterion : bool
        Whether the paper's > 50 % rule holds at the accepted candidate.
    best_candidate : dict
        When not solved: the verified candidate that chance explained best
        (``false_match_probability``, ``camera_from_icrs``, ``parity``), empty when
        no candidate reached the verification; what a frame that fails "looked
        like" and how far it was from being accepted.

    A solved frame's fields but ``status`` are made from the compiled solve's array
    when first read (the same values; a frame's outcome is then ready microseconds
    sooner).
    """

    status: str
    camera: CameraModel | None = None
    camera_from_icrs: np.ndarray | None = None
    stats: MatchCounts | None = None
    matches: dict = field(default_factory=dict)
    rmse_px: float = float("nan")
    delta_x_px: float = float("nan")
    false_match_probability: float = 1.0
    sigma: dict = field(default_factory=dict)
    triangles: int = 0
    candidates: int = 0
    timing_ms: dict = field(default_factory=dict)
    paper_criterion: bool = False
    best_candidate: dict = field(default_factory=dict)

    @property
    def solved(self) -> bool:
        return self.status == "solved"

    def __getattr__(self, name):
        """A field a solve leaves to be made when first read (:class:`Fitted`, every
        field of a solved frame but its status), made and kept."""
        fitted = self.__dict__.get("_fitted")
        if fitted is None or name not in LAZY_FIELDS:
            raise AttributeError(f"'Solution' object has no attribute {name!r}")
        if type(fitted) is tuple:  # what the solve kept: its Fitted made at the first read
            fitted = self.__dict__["_fitted"] = Fitted(*fitted)
        value = getattr(fitted, name)()
        self.__dict__[name] = value
        return value

    def pointing_rad(self) -> tuple[float, float, float]:
        """(RA, Dec, roll) of the optical axis, radians (see :mod:`boresight.geometry`)."""
        return pointing_from_camera(self.camera_from_icrs)

    def as_dict(self, catalog) -> dict:
        """The JSON of ``boresight solve`` (MISSION.md): plain Python values."""
        out = {"status": self.status}
        if self.solved:
            ra, dec, roll = np.degrees(self.pointing_rad())
            stars = catalog.stars
            rows = self.matches["row"]
            sky_ra, sky_dec = np.degrees(stars.ra_rad[rows]), np.degrees(stars.dec_rad[rows])
            out.update({
                "ra_deg": float(ra), "dec_deg": float(dec), "roll_deg": float(roll),
                "camera_from_icrs": np.asarray(self.camera_from_icrs).tolist(),
                "focal_length_px": float(self.camera.focal_length_px),
                "principal_point_px": [float(v) for v in self.camera.principal_point_px],
                "parity": int(self.camera.parity),
                "fov_deg": [float(v) for v in np.degrees(self.camera.fov_rad())],
                "matched": int(len(rows)),
                "stats": self.stats.as_dict(),
                "paper_criterion": bool(self.paper_criterion),
                "rmse_px": float(self.rmse_px), "delta_x_px": float(self.delta_x_px),
                "false_match_probability": float(self.false_match_probability),
                "sigma": {k: (None if v is None else np.asarray(v, float).tolist())
                          for k, v in self.sigma.items()},
                "matches": [
                    {"star": int(i), "x": float(x), "y": float(y),
                     "source_id": int(stars.source_id[r]), "ra_deg": float(a),
                     "dec_deg": float(d), "mag": float(stars.g_mag[r]),
                     "residual_px": float(res)}
                    for i, x, y, r, a, d, res in zip(
                        self.matches["star"], self.matches["x"], self.matches["y"], rows,
                        sky_ra, sky_dec, self.matches["residual_px"], strict=True)],
            })
        elif self.best_candidate:
            best_R = self.best_candidate["camera_from_icrs"]
            ra, dec, roll = np.degrees(pointing_from_camera(best_R))
            out["best_candidate"] = {
                "false_match_probability": float(self.best_candidate["false_match_probability"]),
                "ra_deg": float(ra), "dec_deg": float(dec), "roll_deg": float(roll),
                "parity": int(self.best_candidate["parity"])}
        out.update({"triangles": int(self.triangles), "candidates": int(self.candidates),
                    "timing_ms": dict(self.timing_ms)})
        return out


# A solved frame's Solution holds no lazy field until it is read, and must reach
# __getattr__ then: the class-level defaults of those fields go (__init__ keeps them).
for _name in LAZY_FIELDS & set(vars(Solution)):
    delattr(Solution, _name)


class Fitted:
    """What the compiled call gave of a solved frame (its one array, ``out``, laid out
    as :data:`boresight.solve.outcome.HEAD` says), and the fields of its
    :class:`Solution` made from it when first read (:meth:`Solution.__getattr__`): a
    control centre solving frame after frame reads R, and each Python object made
    costs microseconds when the code is cold (a frame fresh from a camera)."""

    __slots__ = ("_camera", "_out", "_numbers", "_started", "_ended")

    def __init__(self, camera, out, started, ended):
        self._camera, self._out, self._numbers = camera, out, None
        self._started, self._ended = started, ended

    @property
    def _head(self) -> list:
        """The head of ``out`` as Python numbers (made once)."""
        if self._numbers is None:
            self._numbers = self._out[:outcome.HEAD].tolist()
        return self._numbers

    def camera(self) -> CameraModel:
        head = self._head
        return self._camera.refitted(head[outcome.FOCAL], (head[outcome.CX], head[outcome.CY]),
                                     int(head[outcome.PARITY]))

    def camera_from_icrs(self) -> np.ndarray:
        return self._out[outcome.R:outcome.R + 9].reshape(3, 3)

    def stats(self) -> MatchCounts:
        return MatchCounts.of(int(v) for v in self._head[outcome.COUNTS:outcome.COUNTS + 7])

    def matches(self) -> dict:
        k, n = int(self._head[outcome.N_PARAMETERS]), int(self._head[outcome.N_MATCHES])
        start = outcome.HEAD + outcome.fit_size(k)
        t, rows, x, y, predicted_x, predicted_y, residual = (
            self._out[start + i * n:start + (i + 1) * n] for i in range(outcome.PER_MATCH))
        return {"star": t.astype(np.int64), "row": rows.astype(np.int64), "x": x, "y": y,
                "predicted_x": predicted_x, "predicted_y": predicted_y,
                "residual_px": residual}

    def rmse_px(self) -> float:
        return self._head[outcome.RMSE]

    def delta_x_px(self) -> float:
        return self._head[outcome.RMSE] / math.sqrt(2.0)

    def false_match_probability(self) -> float:
        return self._head[outcome.PROBABILITY]

    def sigma(self) -> dict:
        head = self._head
        if not head[outcome.REFITS]:
            return {}
        from boresight.solve.fitting import parameter_errors  # numba, when first read

        k, start = int(head[outcome.N_PARAMETERS]), outcome.HEAD
        A = self._out[start:start + k * k].reshape(k, k)
        errors = parameter_errors(A, self._out[start + k * k], int(self._out[start + k * k + 1]))
        return sigma_dict(errors, bool(head[outcome.FOCAL_FITTED]),
                          bool(head[outcome.CENTRE_FITTED]))

    def triangles(self) -> int:
        return int(self._head[outcome.TRIANGLES])

    def candidates(self) -> int:
        return int(self._head[outcome.CANDIDATES])

    def timing_ms(self) -> dict:
        head = self._head
        return stage_times(head[outcome.JOINING], head[outcome.EXAMINING], head[outcome.FINISHING],
                           self._started, self._ended)

    def paper_criterion(self) -> bool:
        return bool(self._head[outcome.PAPER])

    def best_candidate(self) -> dict:
        return {}


def solved(camera, out, started) -> Solution:
    """The Solution of a solved frame from the compiled call's array ``out`` and the
    given ``camera``, made without the frozen ``__init__``'s object.__setattr__, every
    field but its status (:data:`LAZY_FIELDS`) left to be made when first read."""
    solution = object.__new__(Solution)
    fields = solution.__dict__
    fields["status"] = "solved"
    fields["_fitted"] = camera, out, started, time.perf_counter()  # Fitted's arguments
    return solution


def stage_times(joining: float, examining: float, finishing: float, started: float,
           ended: float | None = None) -> dict:
    """The stages' times (seconds) and the whole solve's since ``started`` (until now, or
    ``ended``), milliseconds rounded to the microsecond."""
    ended = time.perf_counter() if ended is None else ended
    return {"triangles_ms": round(1e3 * joining, 3), "verify_ms": round(1e3 * examining, 3),
            "refine_ms": round(1e3 * finishing, 3),
            "total_ms": round(1e3 * (ended - started), 3)}
