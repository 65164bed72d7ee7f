"""Benchmark star detection, image -> star list: Boresight beside sep, cedar-solve and
tetra3rs, side by side in one run, reported as ratios (peer time / Boresight time).

    BORESIGHT_DATA=../shared/data /tmp/benchvenv/bin/python bench/bench_detect.py [--repeat 15]

The peers live in their own venv, not the project's (cedar-solve pins numpy < 2 and
Pillow < 9, so it goes in with --no-deps); bench/peers.md says how to make it, the versions
measured and each peer's coordinate convention.

What is timed: one call that turns an already decoded frame into a list of sources.
Decoding is excluded for every method.  Every method gets the same pixels: the
float32 (H, W) array of Boresight's `read_frame` (or, if that is not there yet, the
frame decoded with Pillow, RGB(A) to luma), copied once to a writable C-contiguous
float32 array outside the timing; no method's time includes a dtype conversion.
Boresight is timed as `detect_stars(frame)` (one thread), `detect_stars(frame, threads=None)`
and its single-pass `detect_stars_fast(frame)` (one thread); the peers as their standard
call on that array with their defaults:

- sep: `Background(data)`, `data - bkg`, `extract(data_sub, 5.0, err=bkg.globalrms)`;
- cedar-solve: `tetra3.get_centroids_from_image(data)` (its own extractor);
- tetra3rs: `extract_centroids(data)` (all cores, its default), also with `threads=1`,
  and its `extract_centroids_fast(data)` "adequate star tracker" path.

The machine is small and shared, so each frame is first run once per method (warm-up,
and the outputs that are compared), then timed `--repeat` times round-robin over the
methods, the starting method rotating each round; the per-frame figure is the median.
For a frame set the time is the median over frames of those medians and the ratio is
the median over frames of (method median / Boresight median) on the same frame.

The outputs are cross-checked, after conversion to Boresight's convention ((0, 0) is the
centre of the first pixel, x along columns): how many of each method's brightest 20
sources lie within 2 px of a Boresight detection, and how many of the stars that
astrometry.net identified in the frame (frames/reference/astrometry_net_matches.csv)
lie within 2 px of one of the method's brightest 50 sources (at most 31 such stars a
frame; the cut keeps a method that returns thousands of sources from matching by chance).

A time means little without what it finds, so every method is then scored on simulated
frames whose truth is known (`simulated_quality`, skipped with --no-quality): the share
of the SNR >= 10 stars it finds, its photocentre RMS error, and its false detections.
"""

import argparse
import csv
import gc
import json
import os
import statistics
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchcommon import data_dir, version

FRAME_SETS = {"tetra3": "tetra3/*.tiff", "openstartracker": "openstartracker/img*.png"}
SEP_THRESH = 5.0
TOP_N = 20
MATCH_PX = 2.0
SIM_MATCH_PX = 1.5
REF_TOP_N = 50
PACKAGES = ("boresight", "sep", "cedar-solve", "tetra3rs", "numpy", "scipy", "Pillow")


@dataclass
class Item:
    """One frame: its key in the reference table, Boresight's Frame (or None), the pixels."""

    key: str
    frame: Any
    pixels: np.ndarray


@dataclass
class Method:
    """A detector: `run(item)` is what is timed, `xy(result, item)` gives (N, 2) positions
    in Boresight's convention, brightest first."""

    name: str
    run: Callable[[Item], Any]
    xy: Callable[[Any, Item], np.ndarray]


def boresight_api() -> tuple[Any, Any, Any]:
    """(read_frame, detect_stars, detect_stars_fast) from boresight.api, each None where it
    is not there yet."""
    try:
        import boresight.api as api
    except ImportError as error:
        print(f"boresight.api does not import ({error}): Boresight skipped, Pillow decodes")
        return None, None, None
    read_frame = getattr(api, "read_frame", None)
    detect_stars = getattr(api, "detect_stars", None)
    detect_stars_fast = getattr(api, "detect_stars_fast", None)
    if read_frame is None:
        print("boresight.api has no read_frame yet: Pillow decodes the frames")
    if detect_stars is None or read_frame is None:
        print("boresight.api has no read_frame/detect_stars yet: Boresight skipped")
        detect_stars = None
    return read_frame, detect_stars, detect_stars_fast


def decode_with_pillow(path: Path) -> np.ndarray:
    """The fallback decoder: 16-bit grey as is, RGB(A) to luma (ITU-R 601 weights)."""
    from PIL import Image

    pixels = np.asarray(Image.open(path))
    if pixels.ndim == 3:
        pixels = pixels[..., :3].astype(np.float32) @ np.array([0.299, 0.587, 0.114], "f4")
    return pixels


def load_items(data: Path, pattern: str, read_frame) -> list[Item]:
    """Decode every frame of a set once; all methods then share these pixels."""
    items = []
    for path in sorted((data / "frames").glob(pattern)):
        frame = read_frame(path) if read_frame else None
        pixels = frame.pixels if frame is not None else decode_with_pillow(path)
        key = f"{path.parent.name}/{path.name}"
        # A writable copy: Boresight's Frame.pixels is read-only, and sep needs a writable buffer.
        items.append(Item(key, frame, np.array(pixels, dtype=np.float32, order="C")))
    return items


def boresight_methods(detect_stars, detect_stars_fast=None) -> list[Method]:
    """Boresight with its default (one thread) and with all cores (as tetra3rs by default),
    and its single-pass detection (one thread) where it is there."""

    def xy(stars, item: Item) -> np.ndarray:
        return np.column_stack([np.asarray(stars.x), np.asarray(stars.y)]).reshape(-1, 2)

    methods = [Method("boresight", lambda item: detect_stars(item.frame), xy),
               Method("boresight all cores",
                      lambda item: detect_stars(item.frame, threads=None), xy)]
    if detect_stars_fast is not None:
        methods.append(Method("boresight fast", lambda item: detect_stars_fast(item.frame), xy))
    return methods


def sep_method(sep) -> Method:
    """sep: 0-based pixel centres, x along columns, i.e. already Boresight's convention."""

    def run(item: Item):
        bkg = sep.Background(item.pixels)
        data_sub = item.pixels - bkg
        return sep.extract(data_sub, SEP_THRESH, err=bkg.globalrms)

    def xy(objects, item: Item) -> np.ndarray:
        order = np.argsort(-objects["flux"], kind="stable")
        return np.column_stack([objects["x"], objects["y"]])[order].reshape(-1, 2)

    return Method("sep", run, xy)


def cedar_method(tetra3) -> Method:
    """cedar-solve: rows of (y, x) with (0.5, 0.5) the centre of the top-left pixel,
    sorted by spot sum."""

    def run(item: Item):
        return tetra3.get_centroids_from_image(item.pixels)

    def xy(centroids, item: Item) -> np.ndarray:
        return (np.asarray(centroids, dtype=float).reshape(-1, 2)[:, ::-1] - 0.5)

    return Method("cedar-solve", run, xy)


def tetra3rs_methods(tetra3rs) -> list[Method]:
    """tetra3rs: Centroid.x, .y with the origin at the image centre, +x right, +y down,
    i.e. (x + (W - 1) / 2, y + (H - 1) / 2) in Boresight's convention; brightest first."""

    def xy(result, item: Item) -> np.ndarray:
        height, width = item.pixels.shape
        shift = np.array([(width - 1) / 2, (height - 1) / 2])
        points = np.array([(c.x, c.y) for c in result.centroids], dtype=float)
        return points.reshape(-1, 2) + shift

    return [
        Method("tetra3rs", lambda item: tetra3rs.extract_centroids(item.pixels), xy),
        Method("tetra3rs 1 thread",
               lambda item: tetra3rs.extract_centroids(item.pixels, threads=1), xy),
        Method("tetra3rs fast", lambda item: tetra3rs.extract_centroids_fast(item.pixels), xy),
    ]


def peer_methods() -> list[Method]:
    """The peers that import; a missing one is skipped with a message."""
    methods = []
    for module, make in (("sep", sep_method), ("tetra3", cedar_method),
                         ("tetra3rs", tetra3rs_methods)):
        try:
            imported = __import__(module)
        except ImportError as error:
            print(f"{module} does not import ({error}): skipped")
            continue
        made = make(imported)
        methods.extend(made if isinstance(made, list) else [made])
    return methods


def time_frame(methods: list[Method], item: Item, repeat: int) -> tuple[dict, dict]:
    """Per method: the outputs of a warm-up call and `repeat` timings (s), round-robin."""
    outputs = {m.name: m.run(item) for m in methods}
    samples: dict[str, list[float]] = {m.name: [] for m in methods}
    gc.collect()
    gc.disable()
    try:
        for round_ in range(repeat):
            k = round_ % len(methods)
            for method in methods[k:] + methods[:k]:
                start = time.perf_counter()
                method.run(item)
                samples[method.name].append(time.perf_counter() - start)
    finally:
        gc.enable()
    return outputs, samples


def read_references(data: Path) -> dict[str, np.ndarray]:
    """astrometry.net's identified stars per frame key, (N, 2) in Boresight's convention."""
    path = data / "frames" / "reference" / "astrometry_net_matches.csv"
    if not path.is_file():
        return {}
    rows: dict[str, list] = {}
    with path.open(newline="") as file:
        for row in csv.DictReader(file):
            rows.setdefault(row["frame"], []).append((float(row["x"]), float(row["y"])))
    return {key: np.array(points) for key, points in rows.items()}


def within(points: np.ndarray, others: np.ndarray, radius: float = MATCH_PX) -> int:
    """How many of `points` have one of `others` within `radius` px."""
    if len(points) == 0 or len(others) == 0:
        return 0
    distance = np.linalg.norm(points[:, None, :] - others[None, :, :], axis=-1)
    return int(np.count_nonzero(distance.min(axis=1) <= radius))


def frame_row(methods, item, outputs, samples, reference) -> dict:
    """Per method on one frame: median ms, sources, top-20 agreement, reference recall."""
    xys = {m.name: m.xy(outputs[m.name], item) for m in methods}
    base = xys.get("boresight")
    row = {}
    for method in methods:
        xy = xys[method.name]
        row[method.name] = {
            "ms": 1e3 * statistics.median(samples[method.name]),
            "sources": len(xy),
            "top": None if base is None else [within(xy[:TOP_N], base), len(xy[:TOP_N])],
            "ref": (None if reference is None
                    else [within(reference, xy[:REF_TOP_N]), len(reference)]),
        }
    return row


def summarise(methods: list[Method], rows: list[dict]) -> dict:
    """Per method over a frame set: median ms, median ratio to Boresight, summed counts."""
    summary = {}
    for method in methods:
        per_frame = [row[method.name] for row in rows]
        entry = {"median_ms": statistics.median(r["ms"] for r in per_frame),
                 "sources": sum(r["sources"] for r in per_frame), "frames": len(rows)}
        if "boresight" in rows[0]:
            entry["ratio"] = statistics.median(r["ms"] / b["boresight"]["ms"]
                                               for r, b in zip(per_frame, rows, strict=True))
            entry["top20_near_boresight"] = summed(r["top"] for r in per_frame)
        for base, key in (("boresight all cores", "ratio_all_cores"),
                          ("boresight fast", "ratio_fast")):
            if base in rows[0]:
                entry[key] = statistics.median(r["ms"] / b[base]["ms"]
                                               for r, b in zip(per_frame, rows, strict=True))
        references = [r["ref"] for r in per_frame if r["ref"] is not None]
        entry["astrometry_net_recovered"] = summed(references) if references else None
        summary[method.name] = entry
    return summary


def summed(pairs) -> list[int]:
    pairs = list(pairs)
    return [sum(p[0] for p in pairs), sum(p[1] for p in pairs)]


def fraction(pair) -> str:
    return "n/a" if pair is None else f"{pair[0]}/{pair[1]}"


def print_table(set_name: str, summary: dict) -> None:
    frames = next(iter(summary.values()))["frames"]
    print(f"\n{set_name} ({frames} frames)")
    header = (f"{'method':<20} {'ms/frame':>9} {'ratio':>7} {'ratio AC':>8} {'ratio F':>8} "
              f"{'sources':>8} "
              f"{'top20 near boresight':>21} {'astrometry.net stars in top 50':>31}")
    print(header)
    print("-" * len(header))
    for name, entry in summary.items():
        ratio = f"{entry['ratio']:.2f}" if "ratio" in entry else "n/a"
        ratio_1 = f"{entry['ratio_all_cores']:.2f}" if "ratio_all_cores" in entry else "n/a"
        ratio_f = f"{entry['ratio_fast']:.2f}" if "ratio_fast" in entry else "n/a"
        print(f"{name:<20} {entry['median_ms']:>9.2f} {ratio:>7} {ratio_1:>8} {ratio_f:>8} "
              f"{entry['sources']:>8} "
              f"{fraction(entry.get('top20_near_boresight')):>21} "
              f"{fraction(entry['astrometry_net_recovered']):>31}")


def print_frames(set_name: str, items: list[Item], rows: list[dict]) -> None:
    """Per-frame medians (ms) and source counts, for --per-frame."""
    names = list(rows[0])
    print(f"\n{set_name} per frame: ms (sources)")
    print(f"{'frame':<40} " + " ".join(f"{n:>18}" for n in names))
    for item, row in zip(items, rows, strict=True):
        cells = (f"{row[n]['ms']:.2f} ({row[n]['sources']})" for n in names)
        print(f"{Path(item.key).name[:40]:<40} " + " ".join(f"{c:>18}" for c in cells))


def run_set(methods, items, references, repeat: int) -> list[dict]:
    rows = []
    for item in items:
        outputs, samples = time_frame(methods, item, repeat)
        rows.append(frame_row(methods, item, outputs, samples, references.get(item.key)))
    return rows


def simulated_quality(methods: list[Method]) -> dict:
    """What each method finds on simulated frames, whose truth is known: the share of the
    scorable stars with SNR >= 10 detected within 1.5 px, the RMS error at SNR >= 50
    and at SNR 8-12.5, and the detections that are no real object, per true one.

    The frames are the tests' (tests/test_detect_simulated.py): the real catalog through
    Boresight's simulator, 1024x768 px at 5100 px focal length (tetra3's field), 5 %
    false objects, three pointings from rich to sparse, Gaussian PSFs of sigma 0.7, 1 and
    1.5 px.  "boresight all cores" gives the same stars as "boresight" and is left out.
    """
    import boresight.api as api
    from boresight.frames.simulate import SimulationSettings, simulate_frame

    catalog = api.load_catalog()
    camera = api.CameraModel(5100.0, 1024, 768)
    pointings = [(305.0, 40.0, 10.0), (160.0, -60.0, 200.0), (84.0, -3.0, 0.0)]
    methods = [m for m in methods if m.name != "boresight all cores"]
    quality: dict = {}
    print("\nsimulated frames (3 pointings each): detected = SNR >= 10 stars found within "
          f"{SIM_MATCH_PX} px; RMS px at SNR >= 50 and 8-12.5; false = not a real object")
    print(f"{'PSF sigma':>9} {'method':<20} {'detected':>9} {'RMS 50':>8} {'RMS 10':>8} "
          f"{'false':>8}")
    for sigma in (0.7, 1.0, 1.5):
        sims = [simulate_frame(catalog, camera, api.camera_from_pointing(
            ra * api.DEG, dec * api.DEG, roll * api.DEG), SimulationSettings(
            psf_sigma_px=sigma, false_objects=0.05), seed=100 + k, sensor_seed=7)
            for k, (ra, dec, roll) in enumerate(pointings)]
        items = [Item(f"sim{k}", sim.to_frame(), np.array(sim.pixels, dtype=np.float32))
                 for k, sim in enumerate(sims)]
        for method in methods:
            errors, snrs, found, detectable, false, true = [], [], [], [], 0, 0
            for sim, item in zip(sims, items, strict=True):
                xy = method.xy(method.run(item), item)
                truth = sim.truth
                good = truth.scorable(3 * sigma + 2)
                distance = (np.hypot(xy[None, :, 0] - truth.stars.x[good, None],
                                     xy[None, :, 1] - truth.stars.y[good, None]).min(axis=1)
                            if len(xy) else np.full(good.sum(), np.inf))
                hit = distance < SIM_MATCH_PX
                errors.append(distance[hit])
                snrs.append(truth.stars.snr[good][hit])
                found.append(hit)
                detectable.append(truth.stars.snr[good])
                real = truth.is_real(xy[:, 0], xy[:, 1])
                false += int(np.sum(~real))
                true += int(np.sum(real))
            errors, snrs = np.concatenate(errors), np.concatenate(snrs)
            found, detectable = np.concatenate(found), np.concatenate(detectable)
            rms = {band: float(np.sqrt(np.mean(errors[keep] ** 2))) if keep.any() else None
                   for band, keep in (("snr50", snrs >= 50),
                                      ("snr10", (snrs >= 8) & (snrs < 12.5)))}
            entry = {"detected": float(found[detectable >= 10].mean()),
                     "rms_px_snr50": rms["snr50"], "rms_px_snr10": rms["snr10"],
                     "false_per_true": false / max(true, 1)}
            quality.setdefault(str(sigma), {})[method.name] = entry
            print(f"{sigma:>9} {method.name:<20} {entry['detected']:>9.1%} "
                  f"{_px(entry['rms_px_snr50']):>8} {_px(entry['rms_px_snr10']):>8} "
                  f"{entry['false_per_true']:>8.2%}")
    return quality


def _px(value) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15, help="timed calls per method per frame")
    parser.add_argument("--per-frame", action="store_true", help="also print each frame")
    parser.add_argument("--no-quality", action="store_true",
                        help="skip the accuracy of each method on simulated frames")
    args = parser.parse_args()
    data = data_dir("bench_detect")
    command = f"BORESIGHT_DATA={data} {sys.executable} bench/bench_detect.py --repeat {args.repeat}"
    versions = {p: version(p) for p in PACKAGES}
    print(command)
    print("versions: " + ", ".join(f"{p} {v}" for p, v in versions.items()))
    print(f"cores: {os.cpu_count()}; timing: median of {args.repeat} round-robin calls per frame")
    warnings.filterwarnings("ignore", message="Please import", category=DeprecationWarning)

    read_frame, detect_stars, detect_stars_fast = boresight_api()
    methods = (boresight_methods(detect_stars, detect_stars_fast)
               if detect_stars else [])
    methods += peer_methods()
    if not methods:
        sys.exit("bench_detect: nothing to time (no Boresight detect_stars, no peer imports)")
    references = read_references(data)
    results = {}
    for set_name, pattern in FRAME_SETS.items():
        items = load_items(data, pattern, read_frame)
        if not items:
            print(f"\n{set_name}: no frames match {data / 'frames' / pattern}; skipped")
            continue
        rows = run_set(methods, items, references, args.repeat)
        results[set_name] = summarise(methods, rows)
        print_table(set_name, results[set_name])
        if args.per_frame:
            print_frames(set_name, items, rows)
    print("\nratio = median over frames of (method ms / boresight ms); ratio AC the same against"
          " boresight on all cores, ratio F against boresight fast; sources summed over frames;"
          f" near = within {MATCH_PX} px")
    quality = None
    if detect_stars and not args.no_quality:
        quality = simulated_quality(methods)
    print(json.dumps({"command": command, "versions": versions, "repeat": args.repeat,
                      "results": results, "quality": quality}))


if __name__ == "__main__":
    main()
