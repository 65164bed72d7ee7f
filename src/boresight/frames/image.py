"""Reading and writing frames: FITS (astropy), TIFF (tifffile), PNG, JPEG, BMP (Pillow).

A :class:`Frame` holds the pixels as float32 ``image[y, x]`` in the file's own
units (ADU), with the bit depth and saturation level of the stored samples and,
where the file has them, the exposure and the observation time.  Colour images
become luminance with the Rec. 601 weights (0.299, 0.587, 0.114), as Pillow's
"L" mode does; an alpha channel is dropped.

Files are only read; :func:`write_frame` writes a new file atomically (a
temporary file beside it, then a rename), so a reader never sees half a frame.
"""

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from boresight.errors import InputError
from boresight.fileio import atomic_path

FITS_SUFFIXES = (".fits", ".fit", ".fts", ".fits.gz", ".fit.gz")
TIFF_SUFFIXES = (".tif", ".tiff")
PILLOW_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
LUMA_WEIGHTS = (0.299, 0.587, 0.114)


@dataclass(frozen=True, eq=False)
class Frame:
    """One image from a camera.

    Attributes
    ----------
    pixels : numpy.ndarray
        float32 ``(height, width)``, indexed ``[y, x]``, read-only.
    bit_depth : int
        Bits per stored sample (8, 16, 32; 0 for floating-point FITS).
    saturation_level : float
        The value at and above which a pixel is saturated, in pixel units.
    exposure_s : float or None
        Exposure time, where the file records it.
    observed_utc : str or None
        Observation time as in the file (ISO 8601 where FITS ``DATE-OBS``).
    source : str
        The file read, or ``"<array>"``.
    """

    pixels: np.ndarray
    bit_depth: int
    saturation_level: float
    exposure_s: float | None = None
    observed_utc: str | None = None
    source: str = "<array>"

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])


def frame_from_array(pixels, bit_depth: int | None = None, saturation_level: float | None = None,
                     source: str = "<array>", **metadata) -> Frame:
    """Return a :class:`Frame` of a 2-D array, validated as :func:`read_frame` does.

    Examples
    --------
    >>> frame = frame_from_array(np.arange(12, dtype=np.uint16).reshape(3, 4))
    >>> frame.width, frame.height, frame.bit_depth, frame.saturation_level
    (4, 3, 16, 65535.0)
    """
    array = np.asarray(pixels)
    if array.ndim == 3 and array.shape[2] in (3, 4):
        array = _luminance(array)
    if array.ndim != 2:
        raise InputError(f"{source}: a frame must be a 2-D image, got shape {array.shape}")
    values = array.astype(np.float32)
    _check_pixels(values, source)
    if bit_depth is None:
        bit_depth = array.dtype.itemsize * 8 if array.dtype.kind in "ui" else 0
    if saturation_level is None:
        saturation_level = float(2**bit_depth - 1) if bit_depth else float(values.max())
    values.setflags(write=False)
    return Frame(values, int(bit_depth), float(saturation_level), source=source, **metadata)


def read_frame(path: str | os.PathLike) -> Frame:
    """Read a frame from a FITS, TIFF, PNG, JPEG or BMP file (chosen by extension).

    Raises
    ------
    InputError
        If the file is missing, unreadable, of an unknown kind, not 2-D, empty,
        constant or all NaN; the message names the file and says what to do.
    """
    path = Path(path)
    name = path.name.lower()
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if name.endswith(FITS_SUFFIXES):
        return _read_fits(path)
    if name.endswith(TIFF_SUFFIXES):
        return _read_tiff(path)
    if name.endswith(PILLOW_SUFFIXES):
        return _read_pillow(path)
    raise InputError(f"{path}: unknown image type; give a file ending in one of "
                     f"{', '.join(FITS_SUFFIXES + TIFF_SUFFIXES + PILLOW_SUFFIXES)}")


def write_frame(path: str | os.PathLike, pixels: np.ndarray, header: dict | None = None) -> Path:
    """Write a 2-D integer image to FITS, PNG or TIFF (by extension), atomically.

    ``header`` entries go into the FITS header (keys of at most 8 characters) or
    the TIFF description; PNG keeps them as text chunks.
    """
    path = Path(path)
    name = path.name.lower()
    array = np.asarray(pixels)
    if array.ndim != 2:
        raise InputError(f"{path}: can only write a 2-D image, got shape {array.shape}")
    header = header or {}
    with atomic_path(path) as temporary:
        if name.endswith(FITS_SUFFIXES):
            _write_fits(temporary, array, header)
        elif name.endswith(TIFF_SUFFIXES):
            import json

            import tifffile

            tifffile.imwrite(temporary, array, description=json.dumps(header))
        elif name.endswith(".png"):
            _write_png(temporary, array, header)
        else:
            raise InputError(f"{path}: write FITS, TIFF or PNG (by the file's extension)")
    return path


def _read_fits(path: Path) -> Frame:
    from astropy.io import fits

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # astropy warns about odd but readable headers
            with fits.open(path, memmap=False) as hdus:
                hdu = next((h for h in hdus if h.data is not None and h.data.ndim >= 2), None)
                if hdu is None:
                    raise InputError(f"{path}: the FITS file has no image data")
                data, header = np.asarray(hdu.data), hdu.header
                bitpix = int(header.get("BITPIX", 16))
                signed_offset = header.get("BZERO", 0)
    except InputError:
        raise
    except Exception as exc:  # astropy raises OSError, ValueError, TypeError, ...
        raise InputError(f"{path}: not a readable FITS file ({exc})") from exc
    if data.ndim > 2:
        planes = int(np.prod(data.shape[:-2]))
        if planes != 1:
            raise InputError(f"{path}: the image has {planes} planes; give a single 2-D frame")
        data = data.reshape(data.shape[-2:])
    bit_depth = abs(bitpix) if bitpix > 0 else 0
    saturation = header.get("SATURATE", header.get("DATAMAX"))
    if saturation is None and bit_depth:
        unsigned = signed_offset == 2 ** (bit_depth - 1)
        saturation = 2**bit_depth - 1 if unsigned or bit_depth == 8 else 2 ** (bit_depth - 1) - 1
    exposure = header.get("EXPTIME", header.get("EXPOSURE"))
    return frame_from_array(data, bit_depth, saturation, source=str(path),
                            exposure_s=None if exposure is None else float(exposure),
                            observed_utc=header.get("DATE-OBS"))


def _read_tiff(path: Path) -> Frame:
    import tifffile

    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            # Pages of the first one's size are more frames (a stack); smaller ones are
            # previews of it.
            frames = sum(other.shape == page.shape for other in tif.pages)
            data = page.asarray()
            bits = page.bitspersample
            stamp = page.tags.get("DateTime")
    except Exception as exc:  # tifffile raises TiffFileError, ValueError, ...
        raise InputError(f"{path}: not a readable TIFF file ({exc})") from exc
    if frames > 1:
        raise InputError(f"{path}: the TIFF holds {frames} frames of {page.shape}; give a "
                         "single frame (one file a frame)")
    if data.ndim == 3 and data.shape[0] in (3, 4) and data.shape[2] not in (3, 4):
        data = np.moveaxis(data, 0, -1)  # planar RGB
    bit_depth = int(bits) if data.dtype.kind in "ui" else 0
    return frame_from_array(data, bit_depth, source=str(path),
                            observed_utc=None if stamp is None else str(stamp.value))


def _read_pillow(path: Path) -> Frame:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            image.load()
            exif = image.getexif()
            exposure = exif.get_ifd(0x8769).get(0x829A) if exif else None
            stamp = exif.get(0x0132) if exif else None
            mode = image.mode
            data = np.asarray(image)
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable image ({exc})") from exc
    if mode in ("P", "PA"):
        raise InputError(f"{path}: palette images are not star frames; convert it to grey "
                         "or RGB first")
    bit_depth = 16 if mode.startswith("I;16") else 8 if data.dtype == np.uint8 else 32
    return frame_from_array(data, bit_depth, source=str(path),
                            exposure_s=None if exposure is None else float(exposure),
                            observed_utc=None if stamp is None else str(stamp))


def _luminance(rgb: np.ndarray) -> np.ndarray:
    weights = np.asarray(LUMA_WEIGHTS, dtype=np.float32)
    return rgb[..., :3].astype(np.float32) @ weights


def _check_pixels(values: np.ndarray, source: str) -> None:
    if values.size == 0:
        raise InputError(f"{source}: the image is empty (shape {values.shape})")
    finite = np.isfinite(values)
    if not finite.any():
        raise InputError(f"{source}: every pixel is NaN or infinite; no stars can be found")
    if not finite.all():
        raise InputError(f"{source}: {np.count_nonzero(~finite)} pixels are NaN or infinite; "
                         "replace them (for example by the local median) before detection")
    if values.min() == values.max():
        raise InputError(f"{source}: every pixel has the value {values.flat[0]:g}; a constant "
                         "image holds no stars (an exposure that failed?)")


def _write_fits(path: str, array: np.ndarray, header: dict) -> None:
    from astropy.io import fits

    hdu = fits.PrimaryHDU(array)
    for key, value in header.items():
        hdu.header[key[:8].upper()] = value
    hdu.writeto(path, overwrite=True)


def _write_png(path: str, array: np.ndarray, header: dict) -> None:
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    info = PngInfo()
    for key, value in header.items():
        info.add_text(str(key), str(value))
    if array.dtype == np.uint8:
        image = Image.fromarray(array)
    else:
        image = Image.fromarray(np.clip(array, 0, 65535).astype(np.uint16))
    image.save(path, format="PNG", pnginfo=info)
