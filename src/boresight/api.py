"""The public names of Boresight.

>>> from boresight.api import load_catalog, unit_vectors, ARCSEC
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
from boresight.geometry import (
    angle_between,
    camera_from_pointing,
    chord_from_angle,
    pointing_from_camera,
    radec_from_vectors,
    unit_vectors,
)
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
]
