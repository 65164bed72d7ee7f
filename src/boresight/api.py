"""The public names of Boresight: the catalogs, frames to stars, the simulator, the
lost-in-space solve and the telemetry screening.

>>> from boresight.api import load_catalog, unit_vectors, ARCSEC
>>> from boresight.api import SolveSettings, solve_lost_in_space, Check, screen_columns
"""

from boresight.camera import CameraModel
from boresight.catalog.cache import default_cache_dir
from boresight.catalog.cone import ConeIndex
from boresight.catalog.gaia import GAIA_EPOCH_YR, StarTable, read_gaia_binary
from boresight.catalog.pairs import PairCatalog, build_pairs
from boresight.catalog.starcatalog import (
    PAPER_D75_PAIRS,
    PAPER_G75_STARS,
    CatalogInfo,
    StarCatalog,
    load_catalog,
)
from boresight.errors import BoresightError, BoresightWarning, CatalogError, InputError
from boresight.frames.background import Background, estimate_background
from boresight.frames.defects import (
    DefectMap,
    build_defect_map,
    read_defect_map,
    repair_pixels,
    write_defect_map,
)
from boresight.frames.detect import StarList, detect_stars
from boresight.frames.fast import detect_stars_fast
from boresight.frames.image import Frame, frame_from_array, read_frame, write_frame
from boresight.frames.simulate import (
    FrameTruth,
    SimulatedFrame,
    SimulationSettings,
    read_truth,
    simulate_frame,
)
from boresight.geometry import (
    angle_between,
    camera_from_pointing,
    chord_from_angle,
    pointing_from_camera,
    radec_from_vectors,
    unit_vectors,
)
from boresight.solve.lost_in_space import SolveSettings, solve_lost_in_space
from boresight.solve.solution import Solution
from boresight.telemetry.checks import Check, read_checks
from boresight.telemetry.dataframe import FrameScreenResult, screen_frame
from boresight.telemetry.functions import (
    dcm_cofactor,
    dcm_columns,
    dcm_rows,
    dcm_total,
    gravity_meridian,
    quaternion_continuity,
    quaternion_norm,
    sin_cos,
    sum_of_squares,
    thrust_axis,
    unit_vector_sum,
)
from boresight.telemetry.readers import read_table
from boresight.telemetry.screen import CheckResult, ScreenResult, screen_columns
from boresight.telemetry.stream import StreamScreen, screen_stream
from boresight.telemetry.writers import write_table
from boresight.units import ARCMIN, ARCSEC, DEG, MAS

__all__ = [
    "ARCMIN",
    "Background",
    "CameraModel",
    "DefectMap",
    "Frame",
    "StarList",
    "build_defect_map",
    "camera_from_pointing",
    "detect_stars",
    "detect_stars_fast",
    "estimate_background",
    "frame_from_array",
    "pointing_from_camera",
    "read_defect_map",
    "read_frame",
    "repair_pixels",
    "write_defect_map",
    "write_frame",
    "ARCSEC",
    "DEG",
    "GAIA_EPOCH_YR",
    "MAS",
    "PAPER_D75_PAIRS",
    "PAPER_G75_STARS",
    "BoresightError",
    "BoresightWarning",
    "CatalogError",
    "CatalogInfo",
    "ConeIndex",
    "InputError",
    "PairCatalog",
    "StarCatalog",
    "StarTable",
    "angle_between",
    "build_pairs",
    "chord_from_angle",
    "default_cache_dir",
    "load_catalog",
    "radec_from_vectors",
    "read_gaia_binary",
    "unit_vectors",
    # the simulator
    "FrameTruth",
    "SimulatedFrame",
    "SimulationSettings",
    "read_truth",
    "simulate_frame",
    # the lost-in-space solve (paper 000 §4)
    "Solution",
    "SolveSettings",
    "solve_lost_in_space",
    # telemetry screening (paper 001)
    "Check",
    "CheckResult",
    "FrameScreenResult",
    "ScreenResult",
    "StreamScreen",
    "dcm_cofactor",
    "dcm_columns",
    "dcm_rows",
    "dcm_total",
    "gravity_meridian",
    "quaternion_continuity",
    "quaternion_norm",
    "read_checks",
    "read_table",
    "screen_columns",
    "screen_frame",
    "screen_stream",
    "sin_cos",
    "sum_of_squares",
    "thrust_axis",
    "unit_vector_sum",
    "write_table",
]
