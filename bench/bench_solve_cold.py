"""How much of a solve's time is its caches being cold, and of that how much is code and
how much the frame's own sky data: Boresight beside tetra3rs, in one run.

    BORESIGHT_DATA=/work/shared/data .venv-bench/bin/python bench/bench_solve_cold.py \
        [--repeat 40]

Each frame solved by both methods (the star lists, conversions and settings of
`bench_solve.py`: the brightest 30 stars, tetra3rs given the FOV hint) is timed in four
states, `--repeat` times each, round-robin over the states and the methods:

- swept: right after a sum over 64 MB (SWEEP_BYTES, more than the last-level cache), which
  leaves nothing of the method's code or data in any cache: a frame after other work;
- cold: right after a cedar-solve call (on the first tetra3 frame's stars, with its FOV
  hint), which is what `bench_solve.py`'s rotation does to a method's caches;
- other frame: after the cedar-solve call, the method solves another frame of the same
  set (another part of the sky: the same code, other catalog data), then this one;
- same frame: after the cedar-solve call, the method solves this frame, then again;
- warm: the method solves this frame twice in a row, nothing between (the second timed).

So swept − cold is what the last-level cache still held after the cedar-solve call,
cold − other frame is what cold code costs (instructions, branch predictors, the
interpreter, the dispatcher, the plan's small shared arrays), other frame − same frame
what the frame's own catalog data costs, and same frame − warm what the cedar-solve
call evicted anyway. Reported per frame as median µs, and per state the median over
frames of tetra3rs / Boresight.
"""

import argparse
import gc
import json
import logging
import math
import statistics
import sys
import time
import warnings

import numpy as np

from bench_solve import TOP_N, boresight_methods, load_items, tetra3rs_method
from benchcommon import data_dir, version

STATES = ("swept", "cold", "other frame", "same frame", "warm")
SWEEP_BYTES = 64 * 1024 * 1024


def timed_states(run, other, evict, repeat: int, rounds: dict, sweep) -> None:
    """Append to ``rounds[state]`` one timing (s) of ``run`` per state, ``repeat`` times,
    the states in a rotating order."""
    for r in range(repeat):
        for k in range(len(STATES)):
            state = STATES[(r + k) % len(STATES)]
            if state == "swept":
                sweep()
            elif state == "cold":
                evict()
            elif state == "other frame":
                evict()
                other()
            elif state == "same frame":
                evict()
                run()
            else:
                run()
            start = time.perf_counter()
            run()
            rounds[state].append(time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=40, help="timings per state and method")
    args = parser.parse_args()
    data = data_dir("bench_solve_cold")
    print(f"BORESIGHT_DATA={data} {sys.executable} bench/bench_solve_cold.py "
          f"--repeat {args.repeat}")
    packages = ("boresight", "cedar-solve", "tetra3rs", "numba", "numpy")
    print("versions: " + ", ".join(f"{p} {version(p)}" for p in packages))
    warnings.filterwarnings("ignore", message="Please import", category=DeprecationWarning)

    import tetra3
    import tetra3rs

    import boresight.api as api
    from boresight.solve.lost_in_space import solve_lost_in_space

    if not hasattr(np, "math"):  # cedar-solve 0.5.1 calls np.math (bench_solve.py)
        np.math = math
    catalog = api.load_catalog()
    items = load_items(data, api)
    boresight = boresight_methods(solve_lost_in_space, catalog)[0]
    peer = tetra3rs_method(tetra3rs)
    cedar = tetra3.Tetra3()
    logging.getLogger("tetra3.Tetra3").setLevel(logging.WARNING)
    first = items["tetra3"][0]

    def evict():
        cedar.solve_from_centroids(first.cedar_yx, (first.height, first.width),
                                   fov_estimate=first.fov_deg,
                                   fov_max_error=0.05 * first.fov_deg)

    swept = np.ones(SWEEP_BYTES // 8)

    def sweep():
        swept.sum()

    results = {}
    for set_name, set_items in items.items():
        solved = [item for item in set_items
                  if boresight.axis(boresight.run(item)) is not None
                  and peer.axis(peer.run(item)) is not None]
        print(f"\n{set_name}: {len(solved)} frames solved by both (brightest {TOP_N} stars); "
              "median µs per state")
        print(f"{'frame':<36}" + "".join(f"{s:>22}" for s in STATES))
        for i, item in enumerate(solved):
            other = solved[(i + 1) % len(solved)]
            row = {}
            gc.collect()
            gc.disable()
            try:
                for method in (boresight, peer):
                    rounds = {s: [] for s in STATES}
                    timed_states(lambda m=method, it=item: m.run(it),
                                 lambda m=method, it=other: m.run(it), evict, args.repeat,
                                 rounds, sweep)
                    row[method.name] = {s: 1e6 * statistics.median(v) for s, v in rounds.items()}
            finally:
                gc.enable()
            results[item.key] = row
            cells = "".join(f"{row['boresight'][s]:>10.1f} / {row['tetra3rs'][s]:>9.1f}"
                            for s in STATES)
            print(f"{item.key.split('/')[-1][:35]:<36}{cells}")
        frames = [results[item.key] for item in solved]
        if frames:
            ratios = "  ".join(
                f"{s} {statistics.median(f['tetra3rs'][s] / f['boresight'][s] for f in frames):.2f}"
                for s in STATES)
            print(f"tetra3rs / Boresight, median over frames: {ratios}")
    print("\n(each cell: Boresight / tetra3rs)")
    print(json.dumps({"repeat": args.repeat, "states": STATES, "frames": results}))


if __name__ == "__main__":
    main()
