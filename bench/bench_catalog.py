"""Benchmark the catalog of paper 000 §4: build time and peak memory of G7.5 + D7.5,
load time from the cache, and query times of the pair window (14)-(15) and the
cone search, each beside a brute-force reference in the same run, as a ratio.

    .venv/bin/python bench/bench_catalog.py [--repeat 3]

There is no peer for the pair catalog itself: cedar-solve and tetra3rs build
pattern databases of a different kind (minutes, from catalog files this machine
does not have), so the references here are the plain numpy computations the
structures replace.  Builds run in fresh subprocesses so that peak memory is
the build's own.
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from boresight.api import ARCSEC, DEG, angle_between, load_catalog, unit_vectors

_BUILD = """
import json, resource, sys, time
import boresight.api as b
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
c = b.load_catalog(cache_dir=sys.argv[1], rebuild=sys.argv[2] == "build")
seconds = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"seconds": seconds, "peak_rss_mib": peak / 1024,
                  "rss_before_mib": before / 1024, "status": c.info.status}))
"""


def run_subprocess(cache_dir: str, mode: str) -> dict:
    done = subprocess.run([sys.executable, "-c", _BUILD, cache_dir, mode],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def time_call(function, repeat: int) -> float:
    """Median wall time of one call, seconds (calls batched to beat timer resolution)."""
    batch, elapsed = 1, 0.0
    while elapsed < 0.02:
        start = time.perf_counter()
        for _ in range(batch):
            function()
        elapsed = time.perf_counter() - start
        batch *= 2
    batch //= 2
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(batch):
            function()
        samples.append((time.perf_counter() - start) / batch)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as cache_dir:
        builds = [run_subprocess(cache_dir, "build") for _ in range(args.repeat)]
        loads = [run_subprocess(cache_dir, "load") for _ in range(args.repeat)]
        results["build_s"] = statistics.median(b["seconds"] for b in builds)
        results["build_peak_rss_mib"] = max(b["peak_rss_mib"] for b in builds)
        results["rss_before_build_mib"] = builds[0]["rss_before_mib"]
        results["load_s"] = statistics.median(b["seconds"] for b in loads)
        catalog = load_catalog(cache_dir=cache_dir)

        # A typical window of formulas (14)-(15): a 5° side measured with
        # Δx = 1 px at 40"/px (the tetra3 frames) and N_σ = 3.
        d, half = 5.0 * DEG, 3 * 40.0 * ARCSEC
        separation = np.asarray(catalog.pairs.separation_rad)
        results["window_pairs"] = len(catalog.pairs.between(d - half, d + half))
        results["window_s"] = time_call(lambda: catalog.pairs.between(d - half, d + half),
                                        args.repeat * 5)
        results["window_scan_s"] = time_call(
            lambda: np.flatnonzero((separation >= d - half) & (separation <= d + half)),
            args.repeat)

        # The deep list G of §4 for an 11.4° x 8.6° frame: diameter W = 14.3°.
        center, radius = unit_vectors(230.67 * DEG, 11.04 * DEG), 7.15 * DEG
        catalog.cone(center, radius)  # builds the KD-tree once
        results["cone_stars"] = len(catalog.cone(center, radius))
        results["cone_s"] = time_call(lambda: catalog.cone(center, radius), args.repeat * 3)
        vectors = catalog.stars.vectors
        results["cone_scan_s"] = time_call(
            lambda: np.flatnonzero(angle_between(vectors, center) <= radius), args.repeat)

    print(f"build G7.5 + D7.5     {results['build_s']:.2f} s   (aim < 5 s)")
    print(f"  peak memory         {results['build_peak_rss_mib']:.0f} MiB process RSS, "
          f"{results['rss_before_build_mib']:.0f} MiB of it before the build (aim < 1 GB)")
    print(f"load from cache       {results['load_s']:.3f} s (verifying every checksum)")
    print(f"pair window (14)      {results['window_s'] * 1e6:.1f} µs for "
          f"{results['window_pairs']} pairs; linear scan {results['window_scan_s'] * 1e3:.1f} ms "
          f"= {results['window_scan_s'] / results['window_s']:.0f}x slower")
    print(f"cone, W = 14.3°       {results['cone_s'] * 1e3:.2f} ms for {results['cone_stars']} "
          f"stars; brute force {results['cone_scan_s'] * 1e3:.1f} ms "
          f"= {results['cone_scan_s'] / results['cone_s']:.0f}x slower")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
