"""Telemetry screening throughput: samples per second through `screen_columns` with one
check, beside a plain numpy norm of the same samples (the memory-bandwidth reference), in
the same run, reported as a ratio.

    .venv-bench/bin/python bench/bench_telemetry_throughput.py [--samples 10000000] \
        [--repeat 5] [--seed 20240613] [--json OUT.json]

What is built (synthetic, seeded, float64 columns as a reader gives them): N random unit
quaternions (a normal 4-vector normalised, then float32-rounded as telemetered, so ‖q‖² has
a float32-sized scatter), and the N direction-cosine matrices of the same quaternions
(nine columns m11…m33, float32-rounded); 0.1 % of the samples get a spike of 1e-3 on one
argument so that the checks have something to flag, attribute and restore.

What is timed, each `--repeat` times round-robin, garbage collector off, the median
reported (samples/s = N / median):

- `screen_columns(columns, [Check("q", "quaternion_norm", q0..q3)])` and
  `screen_columns(columns, [Check("m", "dcm_total", m11..m33)])`: the defaults (the
  tolerance estimated from the data, 5 robust σ; attribution; no restoration); also with
  `tolerance=` given (no estimate), with `restore=True`, and followed by a read of every
  column of `result.clean` (a changed column is made when first read: that is the cost
  a writer of the clean data adds);
- `StreamScreen(checks, block_rows=262144)` fed the same columns: screening in blocks
  with the scales of the first block, each block's results dropped once counted (its
  peak memory is what screening a file of any length needs beside the file's reader);
- the reference: `np.einsum("ij,ij->i", x, x)` on the same samples already stacked as a
  C-contiguous (N, k) float64 array: one pass over the data, the memory-bandwidth floor of
  any norm check; also `np.sum(x * x, axis=1)` and the sum of the squared columns
  (`c0*c0 + c1*c1 + …`, the reference for data that arrives as columns), for context.

The ratio is (screen median) / (einsum median), one figure per check; the issue's aim is
tens of millions of samples per second per core and a ratio within 3.  numpy here runs
these kernels on one core (no threaded BLAS is involved).  Peak memory: the peak of
`tracemalloc` (numpy reports its buffers to it) over one extra, untimed call of each
kind, beside the input's own size; and the process's peak resident set
(`resource.getrusage`) at the end.
"""

import argparse
import gc
import itertools
import json
import os
import resource
import statistics
import sys
import time
import tracemalloc

import numpy as np

from benchcommon import version

SEED = 20240613
SPIKE_FRACTION = 1e-3
SPIKE = 1e-3
PACKAGES = ("boresight", "numpy", "scipy")
BLOCK_ROWS = 262_144


def quaternion_dcm(q: np.ndarray) -> np.ndarray:
    """(N, 9) row-major rotation matrices of scalar-first unit quaternions."""
    w, x, y, z = q.T
    return np.column_stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])


def make_data(n: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    m = quaternion_dcm(q)
    data = {}
    for name, x in (("quaternion", q), ("dcm", m)):
        x = x.astype(np.float32).astype(np.float64)
        rows = rng.choice(n, size=int(SPIKE_FRACTION * n), replace=False)
        x[rows, rng.integers(0, x.shape[1], len(rows))] += SPIKE
        names = (tuple(f"q{k}" for k in range(4)) if name == "quaternion"
                 else tuple(f"m{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)))
        data[name] = {"stacked": np.ascontiguousarray(x),
                      "columns": {c: np.ascontiguousarray(x[:, k]) for k, c in enumerate(names)},
                      "names": names}
    return data


def methods(data: dict) -> dict:
    """name -> (kind, callable); every callable runs on data prepared outside the timing."""
    from boresight.telemetry.checks import Check
    from boresight.telemetry.screen import screen_columns

    out = {}
    for kind, function, tolerance in (("quaternion", "quaternion_norm", 1e-6),
                                      ("dcm", "dcm_total", 3e-6)):
        d = data[kind]
        columns, names, stacked = d["columns"], d["names"], d["stacked"]
        default = [Check(kind, function, names)]
        given = [Check(kind, function, names, tolerance=tolerance)]
        restore = [Check(kind, function, names, restore=True)]
        out[f"{kind}: screen_columns {function}"] = (
            kind, lambda c=columns, k=default: screen_columns(c, k))
        out[f"{kind}: screen_columns, tolerance given"] = (
            kind, lambda c=columns, k=given: screen_columns(c, k))
        out[f"{kind}: screen_columns, restore=True"] = (
            kind, lambda c=columns, k=restore: screen_columns(c, k))
        out[f"{kind}: screen_columns + clean columns read"] = (
            kind, lambda c=columns, k=default: read_clean(screen_columns(c, k)))
        out[f"{kind}: StreamScreen, blocks of {BLOCK_ROWS:,}"] = (
            kind, lambda c=columns, k=default: in_blocks(c, k))
        out[f"{kind}: einsum on (N, k) [reference]"] = (
            kind, lambda x=stacked: np.einsum("ij,ij->i", x, x))
        out[f"{kind}: np.sum(x*x, axis=1)"] = (kind, lambda x=stacked: np.sum(x * x, axis=1))

        def columnar(c=columns, names=names):
            total = c[names[0]] * c[names[0]]
            for name in names[1:]:
                total += c[name] * c[name]
            return total

        out[f"{kind}: sum of squared columns"] = (kind, columnar)
    return out


def read_clean(result) -> int:
    """Read every clean column (each changed one is made on first read, as a writer
    reads it): the screening's whole cost when its output is used."""
    return sum(len(values) for values in result.clean.values())


def in_blocks(columns: dict, checks: list) -> int:
    """Screen in blocks, each block's results dropped once counted (as a writer would)."""
    from boresight.telemetry.stream import StreamScreen

    stream = StreamScreen(checks, block_rows=BLOCK_ROWS)
    blocks = itertools.chain(stream.feed(columns), stream.close())  # one block at a time
    return sum(int(block.rejected.sum()) for block in blocks)


def check_outputs(data: dict) -> dict:
    """What the checks flag (once, untimed): the spikes should be among the flags."""
    from boresight.telemetry.checks import Check
    from boresight.telemetry.screen import screen_columns

    found = {}
    for kind, function in (("quaternion", "quaternion_norm"), ("dcm", "dcm_total")):
        d = data[kind]
        checks = [Check(kind, function, d["names"])]
        result = screen_columns(d["columns"], checks)
        found[kind] = {"flagged": int(result.rejected.sum()),
                       "flagged_in_blocks": in_blocks(d["columns"], checks),
                       "spiked": int(SPIKE_FRACTION * len(d["stacked"])),
                       "tolerance": float(np.max(result.results[0].tolerance))}
    return found


def peak_memory(call) -> int:
    gc.collect()
    tracemalloc.start()
    try:
        call()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--json", metavar="OUT")
    args = parser.parse_args()
    n = args.samples
    command = (f"{sys.executable} bench/bench_telemetry_throughput.py --samples {n} "
               f"--repeat {args.repeat} --seed {args.seed}"
               + (f" --json {args.json}" if args.json else ""))
    versions = {p: version(p) for p in PACKAGES}
    print(command)
    print("versions: " + ", ".join(f"{p} {v}" for p, v in versions.items()))
    print(f"cores: {os.cpu_count()}; N = {n:,} samples of each kind (synthetic, seed "
          f"{args.seed}); median of {args.repeat} round-robin calls, gc off")
    start = time.perf_counter()
    data = make_data(n, args.seed)
    print(f"data built in {time.perf_counter() - start:.1f} s: quaternions "
          f"{data['quaternion']['stacked'].nbytes / 1e6:.0f} MB, DCMs "
          f"{data['dcm']['stacked'].nbytes / 1e6:.0f} MB (float64, as columns and stacked)")
    found = check_outputs(data)
    for kind, f in found.items():
        print(f"{kind}: {f['flagged']} samples flagged of {f['spiked']} spiked (a spike on a "
              f"component near 0 stays within the window), estimated tolerance "
              f"{f['tolerance']:.2e}; in blocks {f['flagged_in_blocks']} flagged")
    table = methods(data)
    for _, call in table.values():  # warm-up
        call()
    samples: dict[str, list[float]] = {name: [] for name in table}
    names = list(table)
    gc.collect()
    gc.disable()
    try:
        for round_ in range(args.repeat):
            k = round_ % len(names)
            for name in names[k:] + names[:k]:
                begin = time.perf_counter()
                table[name][1]()
                samples[name].append(time.perf_counter() - begin)
            gc.enable()
            gc.collect()
            gc.disable()
    finally:
        gc.enable()
    peaks = {name: peak_memory(call) for name, (_, call) in table.items()}
    results = {}
    for name, (kind, _) in table.items():
        median = statistics.median(samples[name])
        reference = statistics.median(samples[f"{kind}: einsum on (N, k) [reference]"])
        results[name] = {"kind": kind, "median_s": median, "min_s": min(samples[name]),
                         "max_s": max(samples[name]), "samples_per_s": n / median,
                         "ratio_to_einsum": median / reference,
                         "peak_traced_mb": peaks[name] / 1e6}
    header = (f"{'method':<46} {'median s':>9} {'Msamples/s':>11} {'ratio':>7} "
              f"{'peak MB':>9}")
    print()
    print(header)
    print("-" * len(header))
    for name, r in results.items():
        print(f"{name:<46} {r['median_s']:>9.3f} {r['samples_per_s'] / 1e6:>11.1f} "
              f"{r['ratio_to_einsum']:>7.2f} {r['peak_traced_mb']:>9.0f}")
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nratio = median time / median time of einsum on the stacked (N, k) array of the "
          f"same kind; peak MB = tracemalloc peak of one untimed call (input "
          f"{data['quaternion']['stacked'].nbytes / 1e6:.0f} MB of quaternions, "
          f"{data['dcm']['stacked'].nbytes / 1e6:.0f} MB of DCMs, not counted); process peak "
          f"RSS {rss_mb:.0f} MB")
    for kind, function in (("quaternion", "quaternion_norm"), ("dcm", "dcm_total")):
        r = results[f"{kind}: screen_columns {function}"]
        print(f"aim ({function}): >= 1e7 samples/s per core: "
              f"{'MET' if r['samples_per_s'] >= 1e7 else 'not met'} "
              f"({r['samples_per_s'] / 1e6:.1f} M/s); within 3x the plain norm: "
              f"{'MET' if r['ratio_to_einsum'] <= 3 else 'not met'} "
              f"({r['ratio_to_einsum']:.1f}x)")
    document = {"command": command, "versions": versions, "samples": n,
                "repeat": args.repeat, "seed": args.seed, "checks": found,
                "results": results, "peak_rss_mb": rss_mb}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(document, handle, indent=1)
        print(f"JSON written to {args.json}")


if __name__ == "__main__":
    main()
