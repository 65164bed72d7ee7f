"""``boresight detect`` and ``boresight defects build``: frames to stars."""

import sys

from boresight.cli.output import print_csv, print_json, print_table
from boresight.errors import InputError
from boresight.fileio import writable_path
from boresight.frames.defects import build_defect_map, read_defect_map, write_defect_map
from boresight.frames.detect import detect_stars
from boresight.frames.fast import detect_stars_fast
from boresight.frames.image import read_frame


def register(commands) -> None:
    """Add the ``detect`` and ``defects`` subcommands."""
    detect = commands.add_parser(
        "detect", help="find the stars of a frame and their photocentres",
        description="Find the stars of a frame (FITS, TIFF, PNG, JPEG, BMP) and print them, "
        "brightest first, in the paper's pixel convention: (0, 0) is the centre of the first "
        "pixel, x along columns, y along rows.")
    detect.add_argument("frame", metavar="FRAME", help="the image file")
    detect.add_argument("--defects", metavar="MAP", help="defect map from 'defects build'")
    detect.add_argument("--threshold-sigma", type=float, default=5.0,
                        help="detection threshold in noise sigmas (default: %(default)s)")
    detect.add_argument("--psf-sigma-px", type=float, default=None,
                        help="PSF Gaussian sigma in pixels (default: estimated)")
    detect.add_argument("--max-stars", type=int, default=None, help="keep the N brightest")
    detect.add_argument("--fast", action="store_true",
                        help="one pass over the pixels, centres of light (several times faster, "
                        "less precise for faint stars; see detect_stars_fast)")
    detect.add_argument("--gain-e-per-adu", type=float, default=None,
                        help="sensor gain, to include the stars' shot noise in the SNR")
    detect.add_argument("--plot", metavar="OUT.png", help="draw the frame with the stars circled")
    group = detect.add_mutually_exclusive_group()
    group.add_argument("--json", action="store_true", help="print JSON")
    group.add_argument("--csv", action="store_true", help="print CSV")
    detect.set_defaults(run=run_detect)

    defects = commands.add_parser("defects", help="defect maps of a sensor")
    sub = defects.add_subparsers(dest="defects_command", metavar="ACTION", required=True)
    build = sub.add_parser(
        "build", help="derive hot/cold pixels and a flat field from a series of frames",
        description="Derive a defect map from frames of one sensor in which the sky moves "
        "while the defects stay (at least three frames).")
    build.add_argument("frames", nargs="+", metavar="FRAME")
    build.add_argument("-o", "--output", required=True, metavar="MAP.fits")
    build.add_argument("--hot-sigma", type=float, default=5.0,
                       help="hot above this many noise sigmas in all frames but one")
    build.add_argument("--cold-sigma", type=float, default=5.0,
                       help="cold below minus this many sigmas in all frames but one")
    build.add_argument("--json", action="store_true", help="print the summary as JSON")
    build.set_defaults(run=run_defects_build)


def run_detect(args) -> int:
    """Detect the stars of one frame and print them."""
    if args.plot:
        from boresight.report.frames import figure_path

        figure_path(args.plot)
    frame = read_frame(args.frame)
    defects = read_defect_map(args.defects) if args.defects else None
    if args.fast:
        if args.psf_sigma_px is not None:
            raise InputError("--psf-sigma-px sets the windowed centroid's window; --fast has "
                             "none (drop one of the two)")
        stars = detect_stars_fast(frame, threshold_sigma=args.threshold_sigma, defects=defects,
                                  max_stars=args.max_stars, gain_e_per_adu=args.gain_e_per_adu)
    else:
        stars = detect_stars(frame, threshold_sigma=args.threshold_sigma,
                             psf_sigma_px=args.psf_sigma_px, defects=defects,
                             max_stars=args.max_stars, gain_e_per_adu=args.gain_e_per_adu)
    columns = {name: values.tolist() for name, values in stars.columns().items()}
    if args.json:
        print_json({"frame": frame.source, "width": frame.width, "height": frame.height,
                    "count": len(stars), "psf_sigma_px": stars.psf_sigma_px,
                    "noise": stars.noise, "stars": _rows(columns),
                    "rejected_defects": _rows({"x": stars.defect_x.tolist(),
                                               "y": stars.defect_y.tolist()})})
    elif args.csv:
        print_csv(columns)
    else:
        print_table(columns, {"x": ".3f", "y": ".3f", "brightness": ".1f", "peak": ".1f",
                              "snr": ".1f", "background": ".1f"})
        print(f"# {len(stars)} stars, PSF sigma {stars.psf_sigma_px:.2f} px, noise "
              f"{stars.noise:.3g}, {len(stars.defect_x)} hot pixels rejected")
    if args.plot:
        from boresight.report.frames import plot_detections

        plot_detections(frame, stars, args.plot)
        print(f"boresight: wrote {args.plot}", file=sys.stderr)
    return 0 if len(stars) else 1


def run_defects_build(args) -> int:
    """Build a defect map from frames and write it."""
    writable_path(args.output)
    frames = [read_frame(path) for path in args.frames]
    defects = build_defect_map(frames, hot_sigma=args.hot_sigma, cold_sigma=args.cold_sigma)
    write_defect_map(args.output, defects)
    summary = {"output": args.output, "frames": defects.frames,
               "width": defects.shape[1], "height": defects.shape[0],
               "hot_pixels": int(defects.hot.sum()), "cold_pixels": int(defects.cold.sum()),
               "flat_field": defects.flat is not None}
    if args.json:
        print_json(summary)
    else:
        print(f"{summary['hot_pixels']} hot and {summary['cold_pixels']} cold pixels from "
              f"{defects.frames} frames of {summary['width']}x{summary['height']}; flat field "
              f"{'estimated' if defects.flat is not None else 'not estimated (sky too faint)'}; "
              f"wrote {args.output}")
    return 0


def _rows(columns: dict) -> list[dict]:
    return [dict(zip(columns, row, strict=True)) for row in zip(*columns.values(), strict=True)]
