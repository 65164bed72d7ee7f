"""Identification by field of view: how many simulated frames are solved, and what share
of their detectable stars is identified, from 2° to 40°.

    .venv/bin/python bench/bench_fields.py [--frames 20] [--fields 2 3 5 10 20 30 40]
                                           [--seed 5] [--json OUT.json]

The mission's bar: at least 98 % of the catalog stars that are detectable in the frame
identified, at every field from 1° to 40°.  Each frame is simulated from the real
catalog (`simulate_frame`, the simulator's default sensor and 5 % false objects) at a
random pointing and roll over the whole sky, 1024×768 pixels, its stars found by
`detect_stars` and solved by `solve_lost_in_space` given the true focal length.

- detectable: a catalog star whose photocentre lies on the sensor, unsaturated, with the
  simulator's SNR ≥ 10 (its noise-equivalent area 4πσ²);
- isolated: detectable with no other star of more than a tenth of its flux within
  4σ + 2 px (σ the PSF's), so that it can be detected as a star of its own;
- identified: the solution matched a frame star to that very catalog row.

The simulator's flux scale does not change with the field, so its widest fields are far
more crowded than a real wide-field camera's (README, "Wider and narrower fields").
"""

import argparse
import json
import time

import numpy as np

from boresight.api import CameraModel, camera_from_pointing, load_catalog
from boresight.frames.detect import detect_stars
from boresight.frames.simulate import SimulationSettings, simulate_frame
from boresight.solve.lost_in_space import solve_lost_in_space

WIDTH, HEIGHT = 1024, 768
SNR_DETECTABLE = 10.0


def frame_outcome(catalog, fov_deg: float, rng, seed: int) -> dict:
    """Simulate, detect and solve one frame; count its detectable stars identified."""
    focal = 0.5 * WIDTH / np.tan(np.radians(fov_deg) / 2)
    camera = CameraModel(focal, WIDTH, HEIGHT)
    R = camera_from_pointing(rng.uniform(0, 2 * np.pi), np.arcsin(rng.uniform(-1, 1)),
                             rng.uniform(0, 2 * np.pi))
    settings = SimulationSettings(false_objects=0.05)
    simulated = simulate_frame(catalog, camera, R, settings, seed=seed, sensor_seed=seed)
    stars = detect_stars(simulated.to_frame())
    solution = solve_lost_in_space(stars.x, stars.y, WIDTH, HEIGHT, focal, catalog,
                                   position_sigma_px=stars.position_sigma_px())
    truth = simulated.truth.stars
    detectable = np.flatnonzero(truth.is_inside & (truth.snr >= SNR_DETECTABLE)
                                & ~truth.is_saturated)
    found = set(np.asarray(solution.matches["row"]).tolist()) if solution.solved else set()
    identified = np.array([truth.catalog_row[k] in found for k in detectable], dtype=bool)
    radius = 4 * settings.psf_sigma_px + 2
    isolated = np.ones(len(detectable), dtype=bool)
    for i, k in enumerate(detectable):
        distance = np.hypot(truth.x - truth.x[k], truth.y - truth.y[k])
        distance[k] = np.inf
        isolated[i] = not np.any((distance < radius) & (truth.flux_e > 0.1 * truth.flux_e[k]))
    return {"solved": bool(solution.solved), "detectable": int(len(detectable)),
            "identified": int(identified.sum()), "isolated": int(isolated.sum()),
            "isolated_identified": int((identified & isolated).sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20, help="frames per field")
    parser.add_argument("--fields", type=float, nargs="+", default=[2, 3, 5, 10, 20, 30, 40],
                        help="fields of view across the 1024 px side, degrees")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--json", metavar="OUT", help="write the results as JSON to OUT")
    args = parser.parse_args()
    catalog = load_catalog()
    rng = np.random.default_rng(args.seed)
    print(f"{'field':>6} {'solved':>8} {'detectable':>11} {'identified':>11} "
          f"{'isolated':>9} {'identified':>11} {'s':>6}")
    results = {}
    for fov in args.fields:
        start = time.perf_counter()
        outcomes = [frame_outcome(catalog, fov, rng, seed) for seed in range(args.frames)]
        total = {key: sum(o[key] for o in outcomes) for key in outcomes[0]}
        results[f"{fov:g}"] = total
        share = 100 * total["identified"] / max(total["detectable"], 1)
        isolated = 100 * total["isolated_identified"] / max(total["isolated"], 1)
        print(f"{fov:5g}° {total['solved']:>4}/{args.frames:<3} {total['detectable']:>11} "
              f"{share:10.1f}% {total['isolated']:>9} {isolated:10.1f}% "
              f"{time.perf_counter() - start:6.1f}")
    print(f"detectable: on the sensor, unsaturated, SNR >= {SNR_DETECTABLE:g}; isolated: no "
          "star of more than a tenth of its flux within 4 sigma + 2 px; identified: matched "
          "to that catalog row. Mission's bar: 98 % at every field from 1 to 40 degrees.")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump({"frames": args.frames, "seed": args.seed, "fields": results}, handle,
                      indent=1)
        print(f"JSON written to {args.json}")


if __name__ == "__main__":
    main()
