"""The solve's regression set: what a change does to 664 solves, to the bit.

    BORESIGHT_DATA=/work/shared/data .venv/bin/python bench/bench_regress.py solve OUT.pkl
    .venv/bin/python bench/bench_regress.py compare BEFORE.pkl AFTER.pkl

An earlier commit's solves: ``git archive REV | tar -x -C /tmp/rev`` and run ``solve``
with ``PYTHONPATH=/tmp/rev/src NUMBA_CACHE_DIR=/tmp/rev-cache`` (its own numba cache).

Not a benchmark of speed: the record behind the notes' "bit-identical on the 664
regression solves". ``solve`` solves 83 star lists (the 13 real frames' stars, detected as
`bench_solve.py` detects them; 40 frames simulated at seeded pointings with fields of
5-20°; 30 lists of 10-40 random dots with fields of 5-8°) under four settings (the
default, ``refine=False``, ``pattern_index=False``, ``fit_focal_length=False``), each
with the brightest 30 stars and with all of them, and pickles every outcome: status,
triangles, candidates, false-match probability, best candidate, and for a solution its
R, matches, counts, focal length, principal point, RMS, σ, residuals and parity.
``compare`` prints the fields that differ (floats compared exactly), by field, the
lists they differ on, the status changes and how far the probabilities moved.
"""

import argparse
import collections
import math
import pickle
import sys

import numpy as np

from benchcommon import data_dir

SETTINGS = ("default", "refine=False", "pattern_index=False", "fit_focal_length=False")
SIMULATED, RANDOM = 40, 30
SEED = 5


def star_lists(api, data) -> list[tuple]:
    """(key, x, y, width, height, focal length, σ or None) of every list of the set."""
    from bench_solve import load_items
    from boresight.frames.simulate import simulate_frame

    lists = [(item.key, item.x, item.y, item.width, item.height, item.focal_px, item.sigma_px)
             for items in load_items(data, api).values() for item in items]
    catalog = api.load_catalog()
    rng = np.random.default_rng(SEED)
    for i in range(SIMULATED):
        fov = np.radians(rng.uniform(5, 20))
        focal = 512 / np.tan(fov / 2)
        R = api.camera_from_pointing(rng.uniform(0, 2 * np.pi), np.arcsin(rng.uniform(-1, 1)),
                                     rng.uniform(-np.pi, np.pi))
        frame = simulate_frame(catalog, api.CameraModel(focal, 1024, 768), R, seed=i).to_frame()
        stars = api.detect_stars(frame)
        lists.append((f"sim{i}", stars.x, stars.y, 1024, 768, focal, stars.position_sigma_px()))
    for i in range(RANDOM):
        n = int(rng.integers(10, 40))
        lists.append((f"rand{i}", rng.uniform(0, 1024, n), rng.uniform(0, 768, n), 1024, 768,
                      512 / np.tan(np.radians(rng.uniform(2.5, 4))), None))
    return lists


def solve(out_path: str) -> None:
    # The solve from its own module, which older commits have too (PYTHONPATH=their src
    # runs this script on them).
    import boresight.api as api
    from boresight.solve.lost_in_space import SolveSettings, solve_lost_in_space

    catalog = api.load_catalog()
    settings = [None, SolveSettings(refine=False), SolveSettings(pattern_index=False),
                SolveSettings(fit_focal_length=False)]
    out = {}
    for key, x, y, width, height, focal, sigma in star_lists(api, data_dir("bench_regress")):
        for j, chosen in enumerate(settings):
            for n in (30, None):
                s = solve_lost_in_space(x[:n], y[:n], width, height, focal, catalog,
                                        settings=chosen,
                                        position_sigma_px=None if sigma is None else sigma[:n])
                record = dict(status=s.status, triangles=s.triangles, candidates=s.candidates,
                              p=s.false_match_probability,
                              best={k: np.asarray(v) for k, v in s.best_candidate.items()})
                if s.solved:
                    record.update(
                        R=np.asarray(s.camera_from_icrs), star=s.matches["star"],
                        row=s.matches["row"], stats=s.stats.as_dict(),
                        focal=s.camera.focal_length_px, pp=s.camera.principal_point_px,
                        rmse=s.rmse_px, residual=s.matches["residual_px"],
                        sigma={k: None if v is None else np.asarray(v)
                               for k, v in s.sigma.items()},
                        paper=s.paper_criterion, parity=s.camera.parity)
                out[(key, SETTINGS[j], n)] = record
    with open(out_path, "wb") as stream:
        pickle.dump(out, stream)
    print(f"{len(out)} solves, {sum(r['status'] == 'solved' for r in out.values())} solved; "
          f"wrote {out_path}")


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, str) or a is None:
        return a == b
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return False
    return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def compare(before_path: str, after_path: str) -> int:
    with open(before_path, "rb") as stream:
        before = pickle.load(stream)
    with open(after_path, "rb") as stream:
        after = pickle.load(stream)
    if before.keys() != after.keys():
        print("the two files hold different solves; make both with this script's 'solve'")
        return 2
    fields, lists = collections.Counter(), set()
    for key in before:
        for name in before[key].keys() | after[key].keys():
            if not _same(before[key].get(name), after[key].get(name)):
                fields[name] += 1
                lists.add(key[0])
    statuses = collections.Counter((before[k]["status"], after[k]["status"]) for k in before
                                   if before[k]["status"] != after[k]["status"])
    moved = [math.log10(after[k]["p"] / before[k]["p"]) for k in before
             if before[k]["p"] != after[k]["p"] and before[k]["p"] > 0 and after[k]["p"] > 0]
    total = sum(len(record) for record in before.values())
    print(f"{len(before)} solves, {total} fields: {sum(fields.values())} differ")
    for name, count in fields.most_common():
        print(f"  {name}: {count}")
    if lists:
        print("on:", ", ".join(sorted(lists)))
    for (was, now), count in statuses.items():
        print(f"status {was} -> {now}: {count}")
    if moved:
        print(f"false-match probabilities moved by 10^{min(moved):.1f} to 10^{max(moved):.1f} "
              f"({len(moved)} solves)")
    return 0 if not fields else 1


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("solve").add_argument("out")
    comparing = sub.add_parser("compare")
    comparing.add_argument("before")
    comparing.add_argument("after")
    args = parser.parse_args(argv)
    if args.command == "solve":
        solve(args.out)
        return 0
    return compare(args.before, args.after)


if __name__ == "__main__":
    sys.exit(main())
