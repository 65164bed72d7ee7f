"""``boresight simulate``: render a star-tracker frame from the Gaia catalog, with its truth.

Writes the image (FITS, PNG or TIFF by the extension of ``-o``) and a truth JSON
file (star positions, fluxes, SNRs, defects, false objects, camera, R, pointing,
settings) beside it as ``<name>.truth.json`` unless ``--truth`` says where.
"""

import math
import re
from pathlib import Path

import numpy as np

from boresight.camera import CameraModel
from boresight.catalog.starcatalog import load_catalog
from boresight.cli.output import print_json
from boresight.errors import InputError
from boresight.fileio import writable_path
from boresight.frames.simulate import IMAGE_SUFFIXES, SimulationSettings, simulate_frame
from boresight.geometry import camera_from_pointing
from boresight.units import DEG

EXIT_OK = 0

_DEFAULTS = SimulationSettings()


def register(commands) -> None:
    """Add the ``simulate`` subcommand to the subparsers ``commands``."""
    parser = commands.add_parser("simulate", help="render a simulated frame and its ground truth",
                                 description=__doc__)
    pointing = parser.add_argument_group("pointing (degrees)")
    pointing.add_argument("--ra-deg", type=float, default=84.0,
                          help="right ascension of the optical axis (default: %(default)s, Orion)")
    pointing.add_argument("--dec-deg", type=float, default=-3.0,
                          help="declination of the optical axis (default: %(default)s)")
    pointing.add_argument("--roll-deg", type=float, default=0.0,
                          help="position angle of north from image up, counter-clockwise "
                          "(default: %(default)s)")
    camera = parser.add_argument_group("camera")
    camera.add_argument("--focal-length-px", type=float, default=5100.0,
                        help="focal length in pixels (default: %(default)s, an 11.5° x 8.6° field)")
    camera.add_argument("--width", type=int, default=1024, help="columns (default: %(default)s)")
    camera.add_argument("--height", type=int, default=768, help="rows (default: %(default)s)")
    camera.add_argument("--principal-point-px", type=float, nargs=2, metavar=("X", "Y"),
                        help="where the optical axis meets the frame (default: the centre)")
    camera.add_argument("--radial", type=float, nargs="+", default=(), metavar="K",
                        help="radial distortion k1 [k2 [k3]] on tan(field angle)")
    camera.add_argument("--tangential", type=float, nargs=2, default=(0.0, 0.0),
                        metavar=("P1", "P2"), help="tangential distortion p1 p2")
    camera.add_argument("--mirrored", action="store_true",
                        help="mirrored image (parity -1: x flipped about the principal point)")
    _add_sensor_options(parser)
    output = parser.add_argument_group("output")
    output.add_argument("--seed", type=int, default=0, help="seed of noise, false objects, sky")
    output.add_argument("--sensor-seed", type=int, default=0,
                        help="seed of the sensor's PRNU and defects (keep it for a series)")
    output.add_argument("-o", "--output", required=True, metavar="OUT",
                        help=f"image to write ({', '.join(IMAGE_SUFFIXES)})")
    output.add_argument("--truth", metavar="TRUTH.json",
                        help="truth file to write (default: OUT's name with .truth.json)")
    output.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(run=run)


def _add_sensor_options(parser) -> None:
    sensor = parser.add_argument_group("sky, optics and sensor")
    options = [
        ("--mag-limit", None, "render stars with G below this (default: all, G < 10)"),
        ("--psf-sigma-px", _DEFAULTS.psf_sigma_px, "Gaussian PSF sigma, pixels"),
        ("--flux-g0-e", _DEFAULTS.flux_g0_e, "total electrons from a G = 0 star"),
        ("--sky-e", _DEFAULTS.sky_e, "sky level, electrons per pixel"),
        ("--sky-structure-e", _DEFAULTS.sky_structure_e, "RMS of large-scale sky structure, e-"),
        ("--read-noise-e", _DEFAULTS.read_noise_e, "read noise, electrons RMS"),
        ("--prnu", _DEFAULTS.prnu, "pixel response non-uniformity, RMS fraction"),
        ("--vignetting", _DEFAULTS.vignetting, "fractional response loss at the far corner"),
        ("--full-well-e", _DEFAULTS.full_well_e, "electrons at full scale (sets the gain)"),
        ("--gain-e-per-adu", None, "electrons per ADU (default: full well / full scale)"),
        ("--bias-adu", None, "bias, ADU (default: full scale / 256)"),
        ("--hot-pixels-per-mp", _DEFAULTS.hot_pixels_per_mp, "hot pixels per megapixel"),
        ("--cold-pixels-per-mp", _DEFAULTS.cold_pixels_per_mp, "cold pixels per megapixel"),
        ("--false-objects", _DEFAULTS.false_objects,
         "extra blobs not in the catalog, as a FRACTION of the in-frame star count"),
    ]
    for flag, default, text in options:
        suffix = "" if default is None else " (default: %(default)g)"
        sensor.add_argument(flag, type=float, default=default, help=text + suffix)
    sensor.add_argument("--sky-gradient-e-per-px", type=float, nargs=2, metavar=("GX", "GY"),
                        default=(0.0, 0.0), help="sky change per pixel along x and y, e-")
    sensor.add_argument("--bit-depth", type=int, choices=(8, 16), default=_DEFAULTS.bit_depth,
                        help="bits per pixel (default: %(default)s)")


def run(args) -> int:
    """Simulate the frame, write the image and its truth, print a summary."""
    image_path, truth_path = _checked_paths(args)
    camera = _camera(args)
    settings = _with_flag_names(lambda: SimulationSettings(
        mag_limit=args.mag_limit, psf_sigma_px=args.psf_sigma_px, flux_g0_e=args.flux_g0_e,
        sky_e=args.sky_e, sky_gradient_e_per_px=tuple(args.sky_gradient_e_per_px),
        sky_structure_e=args.sky_structure_e, prnu=args.prnu, vignetting=args.vignetting,
        read_noise_e=args.read_noise_e, full_well_e=args.full_well_e,
        gain_e_per_adu=args.gain_e_per_adu, bias_adu=args.bias_adu, bit_depth=args.bit_depth,
        hot_pixels_per_mp=args.hot_pixels_per_mp, cold_pixels_per_mp=args.cold_pixels_per_mp,
        false_objects=args.false_objects))
    R = camera_from_pointing(args.ra_deg * DEG, args.dec_deg * DEG, args.roll_deg * DEG)
    frame = simulate_frame(load_catalog(), camera, R, settings, seed=args.seed,
                           sensor_seed=args.sensor_seed)
    image_path, truth_path = frame.write(image_path, truth_path)
    _print_summary(frame, image_path, truth_path, args.json)
    return EXIT_OK


def _checked_paths(args) -> tuple[Path, Path | None]:
    image_path = Path(args.output)
    if not image_path.name.lower().endswith(IMAGE_SUFFIXES):
        raise InputError(f"-o {args.output}: unknown image type; give a file ending in "
                         f"{', '.join(IMAGE_SUFFIXES)}")
    truth_path = Path(args.truth) if args.truth else None
    for path in (image_path, truth_path):
        if path is not None:
            writable_path(path)
    if truth_path is not None and truth_path.resolve() == image_path.resolve():
        raise InputError(f"--truth {args.truth}: must differ from the image file -o")
    return image_path, truth_path


def _camera(args) -> CameraModel:
    for flag, value in (("--ra-deg", args.ra_deg), ("--roll-deg", args.roll_deg)):
        if not math.isfinite(value):
            raise InputError(f"{flag} {value!r}: must be a finite number of degrees")
    if not (math.isfinite(args.dec_deg) and -90.0 <= args.dec_deg <= 90.0):
        raise InputError(f"--dec-deg {args.dec_deg!r}: must be within [-90, 90] degrees")
    if not (math.isfinite(args.focal_length_px) and args.focal_length_px > 0):
        raise InputError(f"--focal-length-px {args.focal_length_px!r}: must be a positive "
                         "number of pixels, e.g. 5100 for an 11.5° field across 1024 pixels")
    for flag, value in (("--width", args.width), ("--height", args.height)):
        if not 1 <= value <= 20000:
            raise InputError(f"{flag} {value}: must be a number of pixels in [1, 20000]")
    return _with_flag_names(lambda: CameraModel(
        args.focal_length_px, args.width, args.height,
        tuple(args.principal_point_px) if args.principal_point_px else None,
        tuple(args.radial), tuple(args.tangential), -1 if args.mirrored else 1))


def _with_flag_names(build):
    """Call ``build``; an InputError about ``some_setting=…`` is reworded as ``--some-setting``."""
    try:
        return build()
    except InputError as exc:
        message = re.sub(r"^(\w+)=", lambda m: "--" + m.group(1).replace("_", "-") + " ",
                         str(exc))
        raise InputError(message) from exc


def _print_summary(frame, image_path: Path, truth_path: Path, as_json: bool) -> None:
    truth = frame.truth
    stars = truth.stars
    inside = stars.is_inside
    g_inside = stars.g_mag[inside]
    ra, dec, roll = np.degrees(truth.pointing_rad())
    summary = {
        "image": str(image_path), "truth": str(truth_path),
        "ra_deg": float(ra), "dec_deg": float(dec), "roll_deg": float(roll),
        "fov_deg": [float(np.degrees(a)) for a in truth.camera.fov_rad()],
        "stars_in_frame": int(inside.sum()), "stars_rendered": len(stars.x),
        "brightest_g_mag": float(g_inside.min()) if g_inside.size else None,
        "faintest_g_mag": float(g_inside.max()) if g_inside.size else None,
        "saturated_stars": int(stars.is_saturated.sum()),
        "false_objects": len(truth.false_objects.x),
        "hot_pixels": len(truth.defects.hot_x), "cold_pixels": len(truth.defects.cold_x),
        "seed": truth.seed, "sensor_seed": truth.sensor_seed,
    }
    if as_json:
        print_json(summary)
        return
    fov = summary["fov_deg"]
    print(f"pointing  RA {ra:.4f}°  Dec {dec:+.4f}°  roll {roll:.2f}°; field "
          f"{fov[0]:.2f}° x {fov[1]:.2f}° ({truth.camera.width} x {truth.camera.height} px)")
    magnitudes = (f", G {summary['brightest_g_mag']:.2f} to {summary['faintest_g_mag']:.2f}"
                  if g_inside.size else "")
    print(f"stars     {summary['stars_in_frame']} in the frame{magnitudes}; "
          f"{summary['saturated_stars']} saturated")
    print(f"extras    {summary['false_objects']} false objects, {summary['hot_pixels']} hot "
          f"and {summary['cold_pixels']} cold pixels")
    print(f"wrote     {image_path}\n          {truth_path}")
