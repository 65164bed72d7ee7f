"""Reading frames: every format, bit depth and colour layout; bad files get clear errors."""

import numpy as np
import pytest
import tifffile
from astropy.io import fits
from PIL import Image

from boresight.api import InputError, read_frame
from boresight.cli import main


@pytest.fixture
def pattern():
    rng = np.random.default_rng(3)
    return rng.integers(0, 4000, size=(48, 64), dtype=np.uint16)


def test_fits_16_bit_unsigned(tmp_path, pattern):
    path = tmp_path / "frame.fits"
    hdu = fits.PrimaryHDU(pattern)
    hdu.header["EXPTIME"] = 0.25
    hdu.header["DATE-OBS"] = "2026-12-12T01:02:03"
    hdu.writeto(path)
    frame = read_frame(path)
    np.testing.assert_array_equal(frame.pixels, pattern)
    assert (frame.width, frame.height, frame.bit_depth) == (64, 48, 16)
    assert frame.saturation_level == 65535.0
    assert frame.exposure_s == 0.25 and frame.observed_utc == "2026-12-12T01:02:03"


def test_fits_float_and_saturate_keyword(tmp_path, pattern):
    path = tmp_path / "frame.fit"
    hdu = fits.PrimaryHDU(pattern.astype(np.float32) / 3)
    hdu.header["SATURATE"] = 1000.0
    hdu.writeto(path)
    frame = read_frame(path)
    np.testing.assert_allclose(frame.pixels, pattern / 3, rtol=1e-6)
    assert frame.bit_depth == 0 and frame.saturation_level == 1000.0


@pytest.mark.parametrize("dtype,bits", [(np.uint8, 8), (np.uint16, 16)])
def test_tiff_grey(tmp_path, pattern, dtype, bits):
    path = tmp_path / "frame.tiff"
    data = (pattern % 256).astype(dtype) if bits == 8 else pattern
    tifffile.imwrite(path, data)
    frame = read_frame(path)
    np.testing.assert_array_equal(frame.pixels, data)
    assert frame.bit_depth == bits and frame.saturation_level == 2**bits - 1


def test_tiff_rgb_16_bit_becomes_luminance(tmp_path, pattern):
    rgb = np.stack([pattern, pattern // 2, pattern // 4], axis=-1)
    path = tmp_path / "frame.tif"
    tifffile.imwrite(path, rgb, photometric="rgb")
    frame = read_frame(path)
    expected = 0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]
    np.testing.assert_allclose(frame.pixels, expected, rtol=1e-5)
    assert frame.bit_depth == 16


@pytest.mark.parametrize("suffix,mode", [(".png", "L"), (".png", "RGB"), (".png", "RGBA"),
                                        (".bmp", "L"), (".bmp", "RGB")])
def test_pillow_formats(tmp_path, pattern, suffix, mode):
    grey = (pattern % 256).astype(np.uint8)
    if mode == "L":
        data = grey
    else:
        channels = [grey, grey // 2, grey // 3] + ([np.full_like(grey, 255)] if mode == "RGBA"
                                                  else [])
        data = np.stack(channels, axis=-1)
    path = tmp_path / f"frame{suffix}"
    Image.fromarray(data, mode=mode).save(path)
    frame = read_frame(path)
    if mode == "L":
        np.testing.assert_array_equal(frame.pixels, grey)
    else:
        expected = 0.299 * data[..., 0] + 0.587 * data[..., 1] + 0.114 * data[..., 2]
        np.testing.assert_allclose(frame.pixels, expected, rtol=1e-5, atol=1e-4)
    assert frame.bit_depth == 8 and frame.saturation_level == 255


def test_png_16_bit(tmp_path, pattern):
    path = tmp_path / "frame.png"
    Image.fromarray(pattern).save(path)
    frame = read_frame(path)
    np.testing.assert_array_equal(frame.pixels, pattern)
    assert frame.bit_depth == 16


def test_jpeg_reads_close_to_the_original(tmp_path):
    smooth = np.tile(np.linspace(0, 250, 64, dtype=np.float32), (48, 1)).astype(np.uint8)
    path = tmp_path / "frame.jpg"
    Image.fromarray(smooth).save(path, quality=95)
    frame = read_frame(path)
    assert np.abs(frame.pixels - smooth).max() < 6  # lossy, but not garbage


def test_the_real_frames_read_as_documented(data_dir):
    tetra3 = read_frame(next((data_dir / "frames" / "tetra3").glob("*.tiff")))
    assert (tetra3.width, tetra3.height, tetra3.bit_depth) == (1024, 768, 16)
    ost = read_frame(data_dir / "frames" / "openstartracker" / "img0.png")
    assert (ost.width, ost.height, ost.bit_depth) == (1392, 1040, 8)


def _text_as_fits(path):
    path.write_text("this is not a FITS file\n")


def _empty(path):
    path.write_bytes(b"")


@pytest.mark.parametrize("name,make,words", [
    ("text.fits", _text_as_fits, "not a readable FITS"),
    ("empty.png", _empty, "not a readable image"),
    ("empty.tiff", _empty, "not a readable TIFF"),
    ("frame.xyz", lambda p: p.write_text("x"), "unknown image type"),
    ("missing.fits", None, "no such file"),
    ("constant.fits", lambda p: fits.PrimaryHDU(np.full((8, 8), 7, np.int16)).writeto(p),
     "constant"),
    ("nan.fits", lambda p: fits.PrimaryHDU(np.full((8, 8), np.nan, np.float32)).writeto(p),
     "NaN"),
    ("partly_nan.fits", lambda p: fits.PrimaryHDU(
        np.where(np.eye(8) > 0, np.nan, 1.0).astype(np.float32)).writeto(p), "NaN"),
    ("zero.fits", lambda p: fits.PrimaryHDU(np.zeros((0, 8), np.int16)).writeto(p), "empty"),
    ("cube.fits", lambda p: fits.PrimaryHDU(np.ones((3, 8, 8), np.int16)).writeto(p), "planes"),
])
def test_bad_frames_raise_a_clear_error_and_exit_2(tmp_path, capsys, name, make, words):
    path = tmp_path / name
    if make:
        make(path)
    with pytest.raises(InputError, match=words) as error:
        read_frame(path)
    assert str(path) in str(error.value)
    assert main(["detect", str(path)]) == 2
    assert words in capsys.readouterr().err


def test_a_tiff_of_several_frames_is_refused_and_a_preview_page_ignored(tmp_path, pattern):
    """Pages of the first one's size are more frames, refused as a FITS cube is; a smaller
    page after it (a preview) leaves the frame as it is."""
    stack = tmp_path / "stack.tif"
    tifffile.imwrite(stack, pattern.astype(np.uint16))
    tifffile.imwrite(stack, pattern.astype(np.uint16), append=True)
    with pytest.raises(InputError, match="holds 2 frames"):
        read_frame(stack)
    previewed = tmp_path / "previewed.tif"
    tifffile.imwrite(previewed, pattern.astype(np.uint16))
    tifffile.imwrite(previewed, pattern[::4, ::4].astype(np.uint16), append=True)
    np.testing.assert_array_equal(read_frame(previewed).pixels, pattern.astype(np.float32))
