"""Boresight against itself at other commits, in one process: the A/B the notes cite.

    BORESIGHT_DATA=/work/shared/data .venv-bench/bin/python bench/bench_ab.py REV [REV ...] \
        [--rounds 21] [--frames img1,Alt40]

Each REV (anything ``git archive`` takes: a commit, a tag, HEAD~3) is exported from this
repository into a temporary folder as a package named ``boresight_<rev>``, its imports
renamed, beside the working tree's ``boresight``. Every package solves the same star
lists: the brightest 30 stars of each real frame, detected as `bench_solve.py` detects
them, with the frame's focal length. The packages alternate within each round, so a
change of the machine's speed (these machines are shared; it swings twofold between
hours) falls on all of them alike.

Two states are timed, in each round:
- warm: the frame solved twice in a row, the second call timed;
- swept: right after a sum over 64 MB, so that no cache holds the package's code or data.

Reported per frame: the median µs of each package and state, and REV's time over the
working tree's (above 1, the working tree is faster). The first run of a REV compiles
its kernels (numba, a minute or two), cached in the temporary folder for that run only.
"""

import argparse
import gc
import importlib
import re
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

from bench_solve import TOP_N, load_items
from benchcommon import REPO, data_dir

SWEEP_BYTES = 64 * 1024 * 1024
STATES = ("warm", "swept")
IMPORTS = re.compile(r'\b(from|import) boresight\b|"boresight\.')


def exported(rev: str, folder: Path) -> str:
    """``src/boresight`` at ``rev`` written under ``folder`` as package boresight_<rev>
    (its own imports renamed); the package's name."""
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", rev],
                            check=True, capture_output=True, text=True).stdout.strip()
    name = f"boresight_{commit}"
    archive = subprocess.run(["git", "-C", str(REPO), "archive", commit, "src/boresight"],
                             check=True, capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(folder / "export", filter="data")
    (folder / "export" / "src" / "boresight").rename(folder / name)

    def renamed(match):
        text = match.group(0)
        return f'"{name}.' if text.startswith('"') else f"{match.group(1)} {name}"

    for path in (folder / name).rglob("*.py"):
        path.write_text(IMPORTS.sub(renamed, path.read_text()))
    return name


def solver(package: str):
    """The package's ``solve_lost_in_space`` bound to its own catalog."""
    api = importlib.import_module(f"{package}.api")
    solve = importlib.import_module(f"{package}.solve.lost_in_space").solve_lost_in_space
    catalog = api.load_catalog()
    return lambda item: solve(item.x[:TOP_N], item.y[:TOP_N], item.width, item.height,
                              item.focal_px, catalog, position_sigma_px=item.sigma_px[:TOP_N])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("revs", nargs="+", help="commits to compare with the working tree")
    parser.add_argument("--rounds", type=int, default=21, help="timings per package and state")
    parser.add_argument("--frames", default="",
                        help="comma-separated parts of the frames' names to keep (all if empty)")
    args = parser.parse_args()
    data = data_dir("bench_ab.py")
    with tempfile.TemporaryDirectory(prefix="boresight-ab-") as tmp:
        folder = Path(tmp)
        packages = ["boresight"] + [exported(rev, folder) for rev in args.revs]
        sys.path.insert(0, str(folder))
        import boresight.api as api

        items = [item for group in load_items(data, api).values() for item in group]
        wanted = [part for part in args.frames.split(",") if part]
        items = [i for i in items if not wanted or any(w in i.key for w in wanted)]
        solves = {p: solver(p) for p in packages}
        for solve in solves.values():  # compile, read the pattern indices, make the plans
            for item in items:
                solve(item)
        sweep = np.ones(SWEEP_BYTES // 8)
        print(f"{len(items)} frames, {args.rounds} rounds; µs per solve (median), and "
              "each REV's time / the working tree's")
        print(f"{'frame':42s}" + "".join(f"{p[:20]:>22s}" for p in packages))
        for item in items:
            times = {(p, s): [] for p in packages for s in STATES}
            gc.disable()
            for _ in range(args.rounds):
                for package, solve in solves.items():
                    solve(item)
                    began = time.perf_counter()
                    solve(item)
                    times[package, "warm"].append(time.perf_counter() - began)
                    sweep.sum()
                    began = time.perf_counter()
                    solve(item)
                    times[package, "swept"].append(time.perf_counter() - began)
            gc.enable()
            for state in STATES:
                base = statistics.median(times["boresight", state])
                cells = []
                for package in packages:
                    median = statistics.median(times[package, state])
                    cells.append(f"{median * 1e6:12.1f} ({median / base:5.2f})")
                print(f"{item.key.split('/')[-1][:34] + ' ' + state:42s}"
                      + "".join(f"{c:>22s}" for c in cells))


if __name__ == "__main__":
    main()
