"""``boresight solve``: frames (or star lists) to attitude, with a known focal length."""

import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

from boresight.catalog.starcatalog import load_catalog
from boresight.cli.output import print_json
from boresight.errors import InputError
from boresight.frames.defects import read_defect_map
from boresight.frames.detect import detect_stars
from boresight.frames.fast import detect_stars_fast
from boresight.frames.image import read_frame
from boresight.solve.lost_in_space import CRITERIA, SolveSettings, solve_lost_in_space


def register(commands) -> None:
    """Add the ``solve`` subcommand."""
    solve = commands.add_parser(
        "solve", help="identify the stars of frames and find the attitude (known focal length)",
        description="Identify the stars of each frame in the Gaia catalog and find the "
        "attitude, knowing the focal length (paper 000 §4, with a false-match test and a "
        "least-squares refinement). Prints the solution; with several frames, one JSON line "
        "each. Exit 0 when every frame solved, 1 when one did not, 2 on bad input.")
    solve.add_argument("frames", nargs="*", metavar="FRAME", help="image files")
    solve.add_argument("--stars", metavar="STARS.csv",
                       help="a star list instead of a frame: columns x, y (pixels, (0, 0) the "
                       "centre of the first pixel), optionally brightness (to sort them) and "
                       "sigma_px (each position's one-sigma error, to weight the refinement; "
                       "from a frame it comes from the stars' SNR)")
    solve.add_argument("--width", type=int, help="frame width in pixels (with --stars)")
    solve.add_argument("--height", type=int, help="frame height in pixels (with --stars)")
    solve.add_argument("--focal-length-px", type=float, required=True,
                       help="focal length in pixels (the paper's Φ)")
    solve.add_argument("--pixel-error-px", type=float, default=1.0,
                       help="Δx, the star position error in pixels (default: %(default)s)")
    solve.add_argument("--focal-length-tolerance", type=float, default=0.0, metavar="FRACTION",
                       help="relative uncertainty of --focal-length-px (0.005 for 0.5 %%): "
                            "each triangle side is looked for within N_σ·Δx plus this "
                            "fraction of it (default: %(default)s, the paper's windows)")
    solve.add_argument("--n-sigma", type=float, default=3.0,
                       help="N_σ of the pair windows (default: %(default)s)")
    solve.add_argument("--n-delta", type=float, default=3.0,
                       help="N_δ of the match radius N_δ·Δx (default: %(default)s)")
    solve.add_argument("--deep-mag-limit", type=float, default=None,
                       help="G limit of the deep list (default: the catalog's, 10)")
    solve.add_argument("--criterion", choices=CRITERIA, default="probability",
                       help="accept by false-match probability (default) or the paper's "
                       "> 50 %% rule")
    solve.add_argument("--paper-order", action="store_true",
                       help="the paper's search only: the triples in its order (brightest "
                       "first) each joined in the whole bright list's pairs, instead of "
                       "the pattern index first and then the cheapest first; the same "
                       "attitude, more slowly")
    solve.add_argument("--false-match-threshold", type=float, default=1e-6,
                       help="largest false-match probability accepted (default: %(default)s)")
    solve.add_argument("--parity", type=int, choices=(1, -1), default=None,
                       help="allow only this parity (default: both)")
    solve.add_argument("--fit-principal-point", action="store_true",
                       help="also fit the principal point (kept where the frame fixes it "
                       "to 0.1 px)")
    solve.add_argument("--defects", metavar="MAP", help="defect map for detection")
    solve.add_argument("--fast", action="store_true",
                       help="detect in one pass (detect_stars_fast): for tracking")
    solve.add_argument("--threshold-sigma", type=float, default=5.0,
                       help="detection threshold in noise sigmas (default: %(default)s)")
    solve.add_argument("--timeout-s", type=float, default=None, help="give up after this long")
    solve.add_argument("--json", action="store_true", help="print JSON")
    solve.add_argument("--plot", metavar="OUT.png",
                       help="draw the frame with identified stars (one frame only)")
    solve.set_defaults(run=run_solve)


def run_solve(args) -> int:
    """Solve each frame (or the star list) and print the solutions."""
    if bool(args.frames) == bool(args.stars):
        raise InputError("give FRAME arguments or --stars STARS.csv (one of the two)")
    if args.plot and len(args.frames) > 1:
        raise InputError("--plot draws one frame; give a single FRAME with it")
    if args.plot:
        from boresight.report.frames import figure_path

        figure_path(args.plot)
    settings = SolveSettings(pixel_error_px=args.pixel_error_px,
                             focal_length_tolerance=args.focal_length_tolerance,
                             n_sigma=args.n_sigma,
                             n_delta=args.n_delta, deep_mag_limit=args.deep_mag_limit,
                             criterion=args.criterion,
                             triangle_order="paper" if args.paper_order else "cheapest",
                             magnitude_tiers=not args.paper_order,
                             pattern_index=not args.paper_order,
                             false_match_threshold=args.false_match_threshold,
                             parity=args.parity, fit_principal_point=args.fit_principal_point,
                             timeout_s=args.timeout_s)
    if not (args.focal_length_px and args.focal_length_px > 0):
        raise InputError(f"--focal-length-px {args.focal_length_px!r} must be positive")
    defects = read_defect_map(args.defects) if args.defects else None
    catalog = load_catalog()
    jobs = [("stars", args.stars)] if args.stars else [("frame", f) for f in args.frames]
    many = len(jobs) > 1
    all_solved, unreadable = True, 0
    started = time.perf_counter()
    for number, (kind, path) in enumerate(jobs, 1):
        frame = None
        if kind == "stars":
            if not (args.width and args.height and args.width > 0 and args.height > 0):
                raise InputError("--stars needs --width and --height (positive pixels)")
            x, y, sigma = read_star_list(path)
            width, height, stars = args.width, args.height, None
        else:
            try:
                frame = read_frame(path)
                detect = detect_stars_fast if args.fast else detect_stars
                stars = detect(frame, threshold_sigma=args.threshold_sigma, defects=defects)
            except InputError as error:
                if not many:
                    raise
                # One bad file of a batch: said in its line and on stderr, the rest solved.
                unreadable += 1
                print(json.dumps({"input": str(path), "status": "bad_input",
                                  "error": str(error)}), flush=True)
                print(f"boresight: error: {error}", file=sys.stderr)
                _progress(number, len(jobs), started, "bad_input")
                continue
            x, y, width, height = stars.x, stars.y, frame.width, frame.height
            sigma = stars.position_sigma_px()
        solution = solve_lost_in_space(x, y, width, height, args.focal_length_px, catalog,
                                       settings=settings, position_sigma_px=sigma)
        all_solved &= solution.solved
        result = {"input": str(path), **solution.as_dict(catalog)}
        if many:
            print(json.dumps(result, default=_plain, allow_nan=False), flush=True)
            _progress(number, len(jobs), started, solution.status)
        elif args.json:
            print_json(result)
        else:
            _print_summary(result, settings.false_match_threshold)
        if args.plot:
            from boresight.report.solve import plot_solution

            plot_solution(solution, catalog, args.plot, frame=frame, stars=stars or _xy(x, y),
                          width=width, height=height)
            print(f"boresight: wrote {args.plot}", file=sys.stderr)
    if unreadable:
        print(f"boresight: {unreadable} of {len(jobs)} frames could not be read (status "
              "\"bad_input\" in their lines)", file=sys.stderr)
        return 2
    return 0 if all_solved else 1


def read_star_list(path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """x, y and (when it has the column ``sigma_px``) the position errors of a CSV star
    list, sorted by decreasing brightness when it has that column."""
    path = Path(path)
    try:
        with path.open(newline="") as file:
            rows = list(csv.DictReader(file))
    except OSError as error:
        raise InputError(f"{path}: cannot read the star list ({error.strerror})") from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise InputError(f"{path}: not a CSV star list ({error})") from None
    if not rows or not {"x", "y"} <= set(rows[0]):
        raise InputError(f"{path}: a star list needs a header with columns x and y")
    try:
        x = np.array([float(r["x"]) for r in rows])
        y = np.array([float(r["y"]) for r in rows])
        sigma = (np.array([float(r["sigma_px"]) for r in rows]) if "sigma_px" in rows[0]
                 else None)
        if "brightness" in rows[0]:
            order = np.argsort(-np.array([float(r["brightness"]) for r in rows]), kind="stable")
            x, y = x[order], y[order]
            sigma = None if sigma is None else sigma[order]
    except (TypeError, ValueError) as error:
        raise InputError(f"{path}: star positions must be numbers ({error})") from None
    return x, y, sigma


class _xy:
    """Positions to draw when there is no StarList (a CSV star list)."""

    def __init__(self, x, y):
        self.x, self.y = x, y


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def _progress(done: int, total: int, started: float, status: str) -> None:
    elapsed = time.perf_counter() - started
    left = elapsed / done * (total - done)
    end = "\n" if done == total or not sys.stderr.isatty() else "\r"
    print(f"solve: {done}/{total} frames ({status}), {elapsed:.1f} s, ~{left:.0f} s left",
          end=end, file=sys.stderr, flush=True)


RARE = 0.01
"""A best candidate that chance matches as well less often than this is worth a look."""


def _print_summary(result: dict, threshold: float) -> None:
    if result["status"] != "solved":
        print(f"{result['input']}: not solved ({result['status']}) after "
              f"{result['triangles']} triangles, {result['timing_ms']['total_ms']:.0f} ms")
        best = result.get("best_candidate")
        if best:
            p = best["false_match_probability"]
            verdict = "chance explains it" if p >= RARE else (
                "chance rarely matches as well, but only below the threshold "
                f"{threshold:g} is a candidate reported (--false-match-threshold): one to "
                "check (with a better focal length or --focal-length-tolerance, or more "
                "stars), not a solution")
            print(f"  the best candidate (RA {best['ra_deg']:.3f}° Dec {best['dec_deg']:+.3f}°) "
                  f"has a false-match probability of {p:.2g}: {verdict}")
        return
    print(f"{result['input']}: solved, RA {result['ra_deg']:.5f}° Dec {result['dec_deg']:+.5f}° "
          f"roll {result['roll_deg']:.4f}°, focal length {result['focal_length_px']:.2f} px, "
          f"parity {result['parity']:+d}")
    print(f"  {result['matched']} stars identified, RMS {result['rmse_px']:.3f} px, "
          f"false-match probability {result['false_match_probability']:.1e}, "
          f"{result['timing_ms']['total_ms']:.1f} ms; counts {result['stats']}")
