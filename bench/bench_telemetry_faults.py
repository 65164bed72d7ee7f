"""Fault-injection benchmark of telemetry screening by characteristic functions (paper 001):
detection, false rejection, attribution and restoration on clean series built from real
telemetry, beside a per-channel Hampel filter and a PyOD detector on the same data.

    BORESIGHT_DATA=/work/shared/data .venv-bench/bin/python bench/bench_telemetry_faults.py \
        [--quick] [--seed 20240613] [--json OUT.json]

`.venv-bench` needs Boresight (editable, with its readers' pyarrow, pyulog, ccsdspy) and
pyod (`pip install pyod`); the versions measured are printed.  `--quick` uses the first
3,000 samples of each series and fewer repetitions (under a minute); the full run takes
a few minutes on 2 cores.

What is built (clean series, every value a float32 word as telemetered, held in float64):

- quaternions, for the norm (the section of formula (2)): the OPS-SAT attitude estimate
  (opssat/O_Q_FB_FI_EST.csv) without its 72 known-corrupt rows (|‖q‖ − 1| > 1e-3) and its
  1,888 rows exactly (1, 0, 0, 0) (probably estimator resets), 16,084 samples, 10 s
  nominal; and PX4 vehicle_attitude q[0..3] (px4/sample.ulg), 6,461 samples, 93.7 Hz;
- direction-cosine matrices, for formula (2) (dcm_total): the rotation matrix of each of
  those quaternions after normalisation, scalar first (w, x, y, z: PX4's q[0] is w; the
  OPS-SAT order w, x, y, z is the source repository's unconfirmed assumption; the
  invariants do not depend on it, only the attitude's meaning does), rounded to float32;
- r and g for formula (3) (gravity_meridian): the CYGNSS FM07 orbit of APID 394 ENG_PVT
  (39 real packets, 1 Hz, decoded by Boresight's CCSDS reader).  Its position and velocity
  are Earth-fixed (‖v‖ ≈ 7.18 km/s; the run checks it against the packets), so the state
  of the first packet is taken to the inertial frame aligned with the Earth-fixed one at
  that instant (v + ω⊕ × r; z is the Earth's axis, which is all (3) needs) and propagated
  point mass + J2 with scipy's solve_ivp (DOP853) for three orbits, sampled at 1 Hz;
  g is the J2 gravity at r in that frame (μ = 3.986004418e14, J2 = 1.08263e-3,
  Re = 6378137).  Telemetered with independent Gaussian noise, σ_r = 5 m per axis (GPS
  class), σ_g = 1e-5 m/s² (the error of a gravity computed from a 5 m position), then
  rounded to float32.  Screened twice: in the geocentric frame, where r_z and g_z do not
  enter (3), and in a fixed measurement frame rotated from it (Euler z-y-x 40°, 25°, 60°)
  with `transform=`, as the paper's six telemetered projections;
- r and v for formula (1) (unit_vector_sum): the same orbit, σ_v = 0.05 m/s; y is not
  constant, so it is screened by the "slow" preset (Hampel, window 11, 5 σ): at 1 Hz it
  changes by ~1e-3 a sample, a slowly varying parameter in the paper's terms;
- apparent acceleration along the body axis for formula (4) (thrust_axis): the real
  Hedy rocket boost (rocket_hedy/imu.csv, 0–6 s with ‖a‖ > 30 m/s², 600 samples at
  100 Hz less one exact repeat of the previous row; body axes, so m1, the longitudinal
  axis, is the constant −Y); 600 samples is short, so it is repeated with fresh fault
  positions; and a synthetic a = |a|·m1 + noise with m1 the first row of the real PX4
  DCM (the body x axis on the NED axes), |a| the Hedy boost's median ‖a‖, and the noise the
  real PX4 sensor_combined accelerometer's high-pass residual (minus its 9-sample running
  mean) at the attitude times.  Faults go into a only; m1 is the screened reference.
  Both are screened twice: with the paper's window (one Δ per axis from the whole
  series) and, beyond the paper, with `filter = "local"` (the half-width from the
  noise's rolling 31-sample scale: the vibration comes in bursts).

The noise σ of each argument, the unit of the spike amplitudes and of every "in σ"
figure: the noise that was added where the benchmark adds it (orbit, synthetic (4)); the
second-difference robust σ (1.4826/√6 · median |Δ²x|) of the Hedy accelerations; and for
the real quaternions and DCMs the scatter the invariant itself shows, referred to one
component: σ = robust σ(y − E) / rms ‖∇y‖ (‖∇y‖ = 2 for ‖q‖², 2√3 for Σ m²).  That is the
telemetered values' own resolution (OPS-SAT prints 6 significant digits; PX4 and the DCMs
are float32): a rotation's estimation noise keeps ‖q‖ = 1 and is invisible to any
invariant.  Their sample-to-sample scatter, what a per-channel filter must tolerate, is
printed beside it (10³–10⁴ σ for OPS-SAT at 10 s).

What is injected: one fault type at a time, at 1 % of the samples (random positions,
seeded), each fault touching one sample and one argument (chosen at random among the
arguments that may be corrupted) unless its type says otherwise: spikes ±A·σ for
A = 1, 2, 3, 5, 10, 30, 100, 10³, 10⁴, 10⁵; bit flips of the float32 word, every bit 0–31
equally often; dropped components set to 0 and set to NaN; stuck components (the previous
sample's value); sign flips; swaps of two components (two arguments: for a quaternion or a
DCM any other component, for r, v, g, a one of the same vector); zeroed records (every
corruptible argument 0).  Each configuration is repeated with fresh positions until about
600 faults (2,400 for bit flips) are injected (quick: 60, 256).  A fault that leaves the
value unchanged (stuck on an equal value, a sign flip of 0) is dropped from the counts.

What is measured, per series and configuration: detection (injected samples flagged by
the check), false rejection (samples not injected that are flagged), attribution for
single-argument faults on a quaternion or a DCM (of the detected ones: the right argument
alone invalidated), and restoration with `restore=True` (restored value of the corrupted
argument − the clean truth, in σ; median and 95th percentile of |error|).  Every check
is `Check(function, arguments, restore=True)` with the tolerance estimated from the data
(5 robust σ, the defaults), through `screen_columns`.

Reliability, the paper's "достоверность", is taken as the share of the corrupted samples
that are removed.  A single figure needs a fault mix; R here is the mean over the eight
fault types of each type's detection (spikes averaged over their ten amplitudes, bit
flips over the 32 bits), so that the paper's 70–75 % (1), 95–99 % (2), 40–50 % (up to
60 %) (3) and up to 40 % (4) compare; it depends on the mix, which the tables give.

Baselines on the same injected data: Boresight's per-channel Hampel filter
(`rules.hampel`, window 7, on each corruptible argument column separately, a sample
rejected when any channel flags it), as is at 5 σ and with its n_sigma raised (binary
search over a grid) until its false rejection is at most the characteristic function's in
that run, and at most 0.1 %; and PyOD's ECOD over the check's argument vectors (non-finite
values flagged outright and replaced by the column median for the detector), thresholded
on the scores of the clean samples (an oracle threshold that favours the baseline) at the
same false-rejection budgets.

The aims of the telemetry issue, reported against: ≥ 99 % of the corruptions larger than
5 σ rejected with < 0.1 % valid samples lost, for every function; attribution right for
≥ 95 % of the single-argument corruptions of a DCM or quaternion; restoration error within
the noise (taken as a median |error| ≤ 1 σ and a 95th percentile ≤ 3 σ).
"""

import argparse
import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from benchcommon import data_dir, version

SEED = 20240613
FRACTION = 0.01  # of the samples, per fault configuration and repetition
AMPLITUDES = (1, 2, 3, 5, 10, 30, 100, 1e3, 1e4, 1e5)
TYPES = ("spike", "bitflip", "drop_zero", "drop_nan", "stuck", "sign_flip", "swap", "zeroed")
ATTRIBUTED = ("quaternion_norm", "quaternion_continuity", "dcm_total", "dcm_cofactor")
SINGLE = ("spike", "bitflip", "drop_zero", "drop_nan", "stuck", "sign_flip")
NORM_BLIND = ("sign_flip", "swap")
TARGET = {"full": 600, "quick": 60}  # faults per configuration
TARGET_BITS = {"full": 2400, "quick": 256}
QUICK_SAMPLES = 3000
BIT_GROUPS = {"mantissa low (0-11)": range(0, 12), "mantissa high (12-22)": range(12, 23),
              "exponent (23-30)": range(23, 31), "sign (31)": range(31, 32)}
HAMPEL_GRID = (3, 4, 5, 6, 8, 10, 13, 17, 22, 30, 40, 55, 75, 100, 150, 200, 300, 500,
               1000, 3000, 1e4)
AIM_FALSE = 1e-3
PACKAGES = ("boresight", "numpy", "scipy", "pyarrow", "pyulog", "ccsdspy", "pyod",
            "scikit-learn")

MU, J2, RE = 3.986004418e14, 1.08263e-3, 6378137.0
OMEGA_EARTH = 7.2921150e-5  # rad/s
SIGMA_R, SIGMA_V, SIGMA_G = 5.0, 0.05, 1e-5
ORBITS = 3
MEASUREMENT_EULER_DEG = (40.0, 25.0, 60.0)

OPSSAT_Q = tuple(f"CADC100{k} - AVG - 1 Non [OPSSAT]" for k in (2, 3, 4, 5))
PAPER = {"quaternion_norm": "95-99 % (section of (2))", "dcm_total": "95-99 % (2)",
         "dcm_cofactor": "none (beyond the paper)",
         "quaternion_continuity": "none (beyond the paper)",
         "unit_vector_sum": "70-75 % (1)", "gravity_meridian": "40-50 %, up to 60 % (3)",
         "thrust_axis": "up to 40 % (4)"}


@dataclass
class Series:
    """A clean series and how it is screened.

    clean: (N, k) float64 holding float32 values; sigma: (k,) noise per argument;
    corruptible: the argument indices faults may touch; groups: the vectors within which
    a swap stays (None: any other corruptible argument); scatter: (k,) sample-to-sample
    robust σ (what a per-channel filter sees).
    """

    key: str
    function: str
    arguments: tuple[str, ...]
    clean: np.ndarray
    sigma: np.ndarray
    time: np.ndarray
    source: str
    corruptible: tuple[int, ...]
    groups: list | None = None
    check: dict = field(default_factory=dict)
    scatter: np.ndarray | None = None
    sigma_note: str = ""
    # More checks screened together with the series' own: (function, arguments, settings).
    # A sample counts as detected when any check rejects it.
    extra: tuple = ()


# ----------------------------------------------------------------------------- helpers

def robust_sigma(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if x.size else 0.0


def d2_sigma(x: np.ndarray) -> np.ndarray:
    """Per column: 1.4826/√6 · median |Δ²x|, the white-noise σ under a smooth trend."""
    d2 = x[2:] - 2 * x[1:-1] + x[:-2]
    return 1.4826 / math.sqrt(6) * np.median(np.abs(d2), axis=0)


def f32(x: np.ndarray) -> np.ndarray:
    """As telemetered: rounded to float32, held in float64."""
    return np.asarray(x, dtype=np.float32).astype(np.float64)


def quaternion_dcm(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of scalar-first unit quaternions (w, x, y, z):
    v_reference = R v_body (for PX4: body FRD to NED)."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def invariant_sigma(y: np.ndarray, expected: float, gradient_norm: float) -> float:
    """The components' noise that the invariant's scatter implies."""
    return robust_sigma(y - expected) / gradient_norm


def euler_zyx(deg) -> np.ndarray:
    a, b, c = np.radians(deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rx = np.array([[1, 0, 0], [0, math.cos(c), -math.sin(c)], [0, math.sin(c), math.cos(c)]])
    return rz @ ry @ rx


# ----------------------------------------------------------------------------- real data

def load_quaternions(root, read_table) -> dict:
    """OPS-SAT valid rows and PX4 vehicle_attitude: (time, q) each, float32 words."""
    table = read_table(root / "opssat" / "O_Q_FB_FI_EST.csv")
    q = np.column_stack([table.numeric(n) for n in OPSSAT_Q])
    corrupt = np.abs(np.linalg.norm(q, axis=1) - 1) > 1e-3
    reset = np.all(q == [1.0, 0.0, 0.0, 0.0], axis=1)
    keep = ~corrupt & ~reset
    print(f"OPS-SAT: {len(q)} rows, {corrupt.sum()} known corrupt (|‖q‖-1| > 1e-3) and "
          f"{reset.sum()} exactly (1,0,0,0) excluded: {keep.sum()} clean quaternions")
    opssat = (np.asarray(table.time)[keep], f32(q[keep]))
    table = read_table(root / "px4" / "sample.ulg", topics=["vehicle_attitude"])
    q = np.column_stack([table.numeric(f"vehicle_attitude.q[{k}]") for k in range(4)])
    print(f"PX4 vehicle_attitude: {len(q)} quaternions, q[0] = w")
    return {"opssat": opssat, "px4": (np.asarray(table.time), f32(q))}


def quaternion_series(name, t, q, function="quaternion_norm") -> Series:
    """The quaternion series; its σ is from the norm for either check, so that the spike
    amplitudes are the same for quaternion_norm and quaternion_continuity."""
    y = np.sum(q * q, axis=1)
    sigma = invariant_sigma(y, 1.0, 2.0)
    key = (f"quaternion/{name}" if function == "quaternion_norm"
           else f"quaternion-continuity/{name}")
    return Series(key, function, ("q0", "q1", "q2", "q3"), q,
                  np.full(4, sigma), t,
                  "real OPS-SAT quaternions (valid rows)" if name == "opssat"
                  else "real PX4 vehicle_attitude quaternions",
                  (0, 1, 2, 3), scatter=d2_sigma(q),
                  sigma_note="robust σ(‖q‖²-1)/2")


def dcm_series(name, t, q, function="dcm_total") -> Series:
    """The DCM series; its σ is from the sum of squares (2) for either check, so that the
    spike amplitudes are the same for dcm_total and dcm_cofactor."""
    m = f32(quaternion_dcm(q).reshape(len(q), 9))
    y = np.sum(m * m, axis=1)
    sigma = invariant_sigma(y, 3.0, 2 * math.sqrt(3))
    names = tuple(f"m{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
    key = f"dcm/{name}" if function == "dcm_total" else f"dcm-cofactor/{name}"
    return Series(key, function, names, m, np.full(9, sigma), t,
                  f"DCM of the real {name} quaternions (w,x,y,z), float32",
                  tuple(range(9)), scatter=d2_sigma(m), sigma_note="robust σ(Σm²-3)/(2√3)")


def j2_gravity(r: np.ndarray) -> np.ndarray:
    """Point mass + J2 gravitational acceleration at r (N, 3), m/s²."""
    norm = np.linalg.norm(r, axis=-1, keepdims=True)
    z2 = (r[..., 2:3] / norm) ** 2
    k = 1.5 * J2 * (RE / norm) ** 2
    factor = np.concatenate([1 - k * (5 * z2 - 1), 1 - k * (5 * z2 - 1), 1 - k * (5 * z2 - 3)],
                            axis=-1)
    return -MU * r / norm ** 3 * factor


def propagate(r0, v0, t) -> tuple[np.ndarray, np.ndarray]:
    from scipy.integrate import solve_ivp

    def rhs(_, s):
        return np.concatenate([s[3:], j2_gravity(s[:3])])

    solution = solve_ivp(rhs, (t[0], t[-1]), np.concatenate([r0, v0]), method="DOP853",
                         t_eval=t, rtol=1e-11, atol=1e-5)
    return solution.y[:3].T, solution.y[3:].T


def rotate_z(vectors: np.ndarray, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = vectors.T
    return np.column_stack([c * x - s * y, s * x + c * y, z])


def load_orbit(root, read_table, quick) -> dict:
    """The CYGNSS ENG_PVT state, checked, taken inertial, propagated with J2 at 1 Hz."""
    table = read_table(root / "cygnss_ccsds" / "apid00394.tlm",
                       packet_definition=root / "cygnss_ccsds" / "defs" / "ENG_PVT.csv")
    r = np.column_stack([table.numeric(f"DDMI_PVT_SCPOS_{a}") for a in "XYZ"])
    v = np.column_stack([table.numeric(f"DDMI_PVT_SCVEL_{a}") for a in "XYZ"])
    tp = table.numeric("DDMI_PVT_GPS_SEC")
    tp = tp - tp[0]
    omega = np.array([0.0, 0.0, OMEGA_EARTH])
    # Which frame?  Propagate the first packet 38 s both ways and compare with the rest.
    checks = {}
    for frame in ("earth-fixed", "inertial"):
        v0 = v[0] + np.cross(omega, r[0]) if frame == "earth-fixed" else v[0]
        rp, _ = propagate(r[0], v0, tp)
        if frame == "earth-fixed":
            rp = rotate_z(rp, -OMEGA_EARTH * tp)
        checks[frame] = float(np.sqrt(np.mean(np.sum((rp - r) ** 2, axis=1))))
    frame = min(checks, key=checks.get)
    print(f"CYGNSS APID 394 ENG_PVT: {len(r)} packets, ‖r‖ = {np.linalg.norm(r[0]) / 1e3:.1f} "
          f"km, ‖v‖ = {np.linalg.norm(v[0]):.1f} m/s; first state propagated over the "
          f"{tp[-1]:.0f} s of packets: rms position residual "
          + ", ".join(f"{k} {val:.1f} m" for k, val in checks.items()) + f" -> {frame}")
    r0 = r[0]
    v0 = v[0] + np.cross(omega, r[0]) if frame == "earth-fixed" else v[0]
    a = 1 / (2 / np.linalg.norm(r0) - v0 @ v0 / MU)
    period = 2 * math.pi * math.sqrt(a ** 3 / MU)
    n = QUICK_SAMPLES if quick else int(ORBITS * period)
    t = np.arange(n, dtype=np.float64)
    r_true, v_true = propagate(r0, v0, t)
    g_true = j2_gravity(r_true)
    print(f"orbit: a = {a / 1e3:.1f} km, period {period:.0f} s; propagated point mass + J2 "
          f"(solve_ivp DOP853) {n} s at 1 Hz; formula (3) on the truth: max |r_x g_y - r_y g_x|"
          f" / (|r||g|) = {np.max(np.abs(np.cross(r_true, g_true)[:, 2]) / (np.linalg.norm(r_true, axis=1) * np.linalg.norm(g_true, axis=1))):.1e}")  # noqa: E501
    return {"t": t, "r": r_true, "v": v_true, "g": g_true, "frame": frame,
            "residual_m": checks, "period_s": period}


def orbit_series(orbit, rng) -> list[Series]:
    t, n = orbit["t"], len(orbit["t"])
    r = f32(orbit["r"] + rng.normal(0, SIGMA_R, (n, 3)))
    v = f32(orbit["v"] + rng.normal(0, SIGMA_V, (n, 3)))
    g = f32(orbit["g"] + rng.normal(0, SIGMA_G, (n, 3)))
    source = (f"CYGNSS ENG_PVT orbit propagated with J2, {n} s at 1 Hz, noise σ_r {SIGMA_R:g} "
              f"m, σ_v {SIGMA_V:g} m/s, σ_g {SIGMA_G:g} m/s², float32")
    rv = Series("orbit_rv", "unit_vector_sum", ("rx", "ry", "rz", "vx", "vy", "vz"),
                np.column_stack([r, v]), np.array([SIGMA_R] * 3 + [SIGMA_V] * 3), t,
                source, tuple(range(6)), [[0, 1, 2], [3, 4, 5]], {"filter": "slow"},
                sigma_note="added noise")
    rg = Series("orbit_rg/geocentric", "gravity_meridian", ("rx", "ry", "rz", "gx", "gy", "gz"),
                np.column_stack([r, g]), np.array([SIGMA_R] * 3 + [SIGMA_G] * 3), t,
                source + ", geocentric axes", tuple(range(6)), [[0, 1, 2], [3, 4, 5]],
                sigma_note="added noise")
    # The same orbit telemetered on measurement axes: r_m = M r, and transform = Mᵀ.
    m = euler_zyx(MEASUREMENT_EULER_DEG)
    rm = f32((orbit["r"] + rng.normal(0, SIGMA_R, (n, 3))) @ m.T)
    gm = f32((orbit["g"] + rng.normal(0, SIGMA_G, (n, 3))) @ m.T)
    rgm = Series("orbit_rg/measurement", "gravity_meridian",
                 ("rx", "ry", "rz", "gx", "gy", "gz"), np.column_stack([rm, gm]),
                 np.array([SIGMA_R] * 3 + [SIGMA_G] * 3), t,
                 source + f", measurement axes (Euler zyx {MEASUREMENT_EULER_DEG} deg), "
                 "transform=", tuple(range(6)), [[0, 1, 2], [3, 4, 5]],
                 {"transform": m.T.copy()}, sigma_note="added noise")
    return [rv, rg, rgm]


def thrust_series(root, read_table, quaternions, quick) -> list[Series]:
    table = read_table(root / "rocket_hedy" / "imu.csv")
    ts = table.numeric("ts")
    a = np.column_stack([table.numeric(n) for n in ("Ax", "Ay", "Az")])
    norm = np.linalg.norm(a, axis=1)
    boost = (ts >= 0) & (ts <= 6) & (norm > 30)
    index = np.flatnonzero(boost)
    repeat = np.zeros(len(a), dtype=bool)
    repeat[1:] = np.all(a[1:] == a[:-1], axis=1)
    keep = index[~repeat[index]]
    ab = f32(a[keep])
    axis = np.array([0.0, np.sign(np.median(ab[:, 1])), 0.0])
    alignment = np.abs(ab[:, 1]) / np.linalg.norm(ab, axis=1)
    print(f"Hedy boost: {boost.sum()} samples 0-6 s with ‖a‖ > 30 m/s², {len(index) - len(keep)}"
          f" exact repeat(s) excluded, median ‖a‖ {np.median(np.linalg.norm(ab, axis=1)):.1f}"
          f" m/s², |Ay|/‖a‖ median {np.median(alignment):.4f}, 5th pct "
          f"{np.percentile(alignment, 5):.4f}; m1 = {axis.tolist()}")
    args = ("a1", "a2", "a3", "m11", "m12", "m13")
    hedy = Series("thrust/hedy", "thrust_axis", args,
                  np.column_stack([ab, np.tile(axis, (len(ab), 1))]),
                  np.concatenate([d2_sigma(ab), np.ones(3)]), ts[keep],
                  "real Hedy boost accelerations (body axes), m1 = longitudinal axis",
                  (0, 1, 2), [[0, 1, 2]], sigma_note="second-difference σ (vibration)")
    # Synthetic: |a| m1 with the real PX4 attitude and the real PX4 accelerometer noise.
    t, q = quaternions["px4"]
    sensors = read_table(root / "px4" / "sample.ulg", topics=["sensor_combined"])
    acc = np.column_stack([sensors.numeric(f"sensor_combined.accelerometer_m_s2[{k}]")
                           for k in range(3)])
    from scipy.ndimage import uniform_filter1d

    residual = acc - uniform_filter1d(acc, 9, axis=0, mode="nearest")
    at = np.clip(np.searchsorted(sensors.time, t), 0, len(acc) - 1)
    noise = residual[at]
    m1 = quaternion_dcm(q).transpose(0, 2, 1)[:, 0, :]  # first row of C = Rᵀ: body x in NED
    magnitude = float(np.median(np.linalg.norm(ab, axis=1)))
    asyn = f32(magnitude * m1 + noise)
    synthetic = Series("thrust/px4-synthetic", "thrust_axis", args,
                       np.column_stack([asyn, f32(m1)]),
                       np.concatenate([np.array([robust_sigma(c) for c in noise.T]),
                                       np.ones(3)]), t,
                       f"synthetic a = {magnitude:.1f} m/s² · m1 (real PX4 DCM row 1) + real "
                       "PX4 accelerometer noise", (0, 1, 2), [[0, 1, 2]],
                       sigma_note="robust σ of the added real noise")
    # Beyond the paper: the same two with the window's half-width from the local noise
    # (filter = "local"), for vibration that comes in bursts.
    local = [replace(s, key=s.key + "-local", check={"filter": "local"},
                                 source=s.source + "; filter = local (rolling 31-sample scale)")
             for s in (hedy, synthetic)]
    return [hedy, synthetic, *local]


def build_series(root, quick, rng) -> list[Series]:
    from boresight.telemetry.readers import read_table

    quaternions = load_quaternions(root, read_table)
    series = []
    for name, (t, q) in quaternions.items():
        series.append(quaternion_series(name, t, q))
    for name, (t, q) in quaternions.items():
        series.append(quaternion_series(name, t, q, "quaternion_continuity"))
    for name, (t, q) in quaternions.items():
        series.append(dcm_series(name, t, q))
    for name, (t, q) in quaternions.items():
        series.append(dcm_series(name, t, q, "dcm_cofactor"))
    orbit = load_orbit(root, read_table, quick)
    rv, rg, rgm = orbit_series(orbit, rng)
    series += [rv, rg, rgm]
    thrust = thrust_series(root, read_table, quaternions, quick)
    series += thrust
    # Beyond the paper's filters: (1) and (4) screened by the cubic through the neighbours
    # (for (4) each component, with the scale over 31 samples to follow the vibration's
    # bursts).  Last, so that every other row's faults are drawn as before they were added.
    series.append(replace(rv, key="orbit_rv-smooth", check={"filter": "smooth"},
                          source=rv.source + "; filter = smooth (cubic through ±2 neighbours)"))
    smooth = {"filter": "smooth", "window": 31}
    series += [replace(s, key=s.key + "-smooth", check=smooth,
                       source=s.source + "; filter = smooth, window = 31")
               for s in thrust[:2]]
    # (4) cannot see an error along the thrust: the magnitude can (formula (1)'s sum of
    # squares, smooth under steady thrust), screened beside it.
    series += [replace(s, key=s.key + "-smooth+magnitude", check=smooth,
                       extra=(("sum_of_squares", s.arguments[:3], smooth),),
                       source=s.source + "; filter = smooth, window = 31; with "
                       "sum_of_squares(a), the same filter")
               for s in thrust[:2]]
    # (3) in geocentric axes cannot see r_z or g_z: formula (1) over the same r and g (the
    # two unit vectors nearly opposite, their summed projections near 0 and smooth) can,
    # screened beside it.
    series.append(replace(rg, key=rg.key + "+unit_vectors",
                          extra=(("unit_vector_sum", rg.arguments, {"filter": "smooth"}),),
                          source=rg.source + "; with unit_vector_sum(r, g), filter = smooth"))
    if quick:
        for s in series:
            n = min(len(s.clean), QUICK_SAMPLES)
            s.clean, s.time = s.clean[:n], s.time[:n]
    return series


# ----------------------------------------------------------------------------- faults

@dataclass
class Injection:
    faulty: np.ndarray      # (N, k)
    rows: np.ndarray        # (M,) injected samples
    target: np.ndarray      # (M,) the corrupted argument (-1: every corruptible one)
    partner: np.ndarray     # (M,) the second argument of a swap, else -1
    bits: np.ndarray        # (M,) bit flipped, else -1
    size: np.ndarray        # (M,) largest |faulty - clean| / σ over the arguments


def flip_bits(values: np.ndarray, bits: np.ndarray) -> np.ndarray:
    words = np.asarray(values, dtype=np.float32).view(np.uint32)
    flipped = words ^ (np.uint32(1) << bits.astype(np.uint32))
    return flipped.view(np.float32).astype(np.float64)


def inject(series: Series, kind: str, amplitude, rng) -> Injection:
    clean = series.clean
    n = len(clean)
    m = max(1, int(round(FRACTION * n)))
    rows = np.sort(rng.choice(np.arange(1, n), size=m, replace=False))
    corruptible = np.array(series.corruptible)
    target = rng.choice(corruptible, size=m)
    partner = np.full(m, -1)
    bits = np.full(m, -1)
    faulty = clean.copy()
    with np.errstate(over="ignore", invalid="ignore"):
        if kind == "spike":
            sign = rng.choice([-1.0, 1.0], size=m)
            faulty[rows, target] += sign * amplitude * series.sigma[target]
        elif kind == "bitflip":
            bits = rng.integers(0, 32, size=m)
            faulty[rows, target] = flip_bits(clean[rows, target], bits)
        elif kind == "drop_zero":
            faulty[rows, target] = 0.0
        elif kind == "drop_nan":
            faulty[rows, target] = np.nan
        elif kind == "stuck":
            faulty[rows, target] = clean[rows - 1, target]
        elif kind == "sign_flip":
            faulty[rows, target] = -clean[rows, target]
        elif kind == "swap":
            for i, k in enumerate(target):
                group = corruptible if series.groups is None else next(
                    np.array(g) for g in series.groups if k in g)
                partner[i] = rng.choice(group[group != k])
            faulty[rows, target] = clean[rows, partner]
            faulty[rows, partner] = clean[rows, target]
        elif kind == "zeroed":
            target[:] = -1
            faulty[np.ix_(rows, corruptible)] = 0.0
        else:
            raise ValueError(kind)
        change = np.abs(faulty[rows] - clean[rows]) / series.sigma
    change = np.where(np.isnan(faulty[rows]), np.inf, change)
    size = change.max(axis=1)
    effective = size > 0
    keep = effective
    return Injection(faulty, rows[keep], target[keep], partner[keep], bits[keep], size[keep])


def configurations():
    for kind in TYPES:
        if kind == "spike":
            for amplitude in AMPLITUDES:
                yield kind, amplitude
        else:
            yield kind, None


def label(kind, amplitude) -> str:
    return f"spike {amplitude:g}σ" if kind == "spike" else kind


# ----------------------------------------------------------------------------- methods

def make_checks(series: Series) -> list:
    from boresight.telemetry.checks import Check

    name = series.key.replace("/", "-")
    return [Check(name, series.function, series.arguments, restore=True, **series.check),
            *(Check(f"{name}-{function}", function, arguments, restore=True, **settings)
              for function, arguments, settings in series.extra)]


def screen(series: Series, faulty: np.ndarray):
    from boresight.telemetry.screen import screen_columns

    columns = {name: faulty[:, k] for k, name in enumerate(series.arguments)}
    return screen_columns(columns, make_checks(series), time=series.time)


def hampel_flags(series: Series, faulty: np.ndarray, n_sigma: float, cache: dict):
    from boresight.telemetry.rules import hampel

    if n_sigma not in cache:
        flags = np.zeros(len(faulty), dtype=bool)
        for k in series.corruptible:
            flags |= hampel(faulty[:, k], n_sigma=n_sigma)
        cache[n_sigma] = flags
    return cache[n_sigma]


def hampel_at_budget(series, faulty, clean_mask, budget, cache):
    """The smallest grid n_sigma whose false rejection is within budget (binary search;
    the flags shrink as n_sigma grows)."""
    lo, hi = 0, len(HAMPEL_GRID) - 1

    def false_rate(i):
        return hampel_flags(series, faulty, HAMPEL_GRID[i], cache)[clean_mask].mean()

    if false_rate(hi) > budget:
        return HAMPEL_GRID[hi], hampel_flags(series, faulty, HAMPEL_GRID[hi], cache), False
    while lo < hi:
        mid = (lo + hi) // 2
        if false_rate(mid) <= budget:
            hi = mid
        else:
            lo = mid + 1
    return HAMPEL_GRID[lo], hampel_flags(series, faulty, HAMPEL_GRID[lo], cache), True


def ecod_scores(faulty: np.ndarray):
    from pyod.models.ecod import ECOD

    x = faulty.copy()
    bad = ~np.all(np.isfinite(x), axis=1)
    for k in range(x.shape[1]):
        column = x[:, k]
        finite = np.isfinite(column)
        column[~finite] = np.median(column[finite]) if finite.any() else 0.0
    x = np.clip(x, -1e30, 1e30)
    detector = ECOD()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        detector.fit(x)
    return np.asarray(detector.decision_scores_, dtype=np.float64), bad


def ecod_at_budget(scores, bad, clean_mask, budget):
    """Flags with a threshold on the clean samples' scores: at most budget of them above."""
    clean_scores = np.sort(scores[clean_mask & ~bad])[::-1]
    allowed = int(math.floor(budget * clean_mask.sum())) - int((bad & clean_mask).sum())
    allowed = min(max(allowed, 0), len(clean_scores) - 1)
    threshold = clean_scores[allowed] if len(clean_scores) else np.inf
    return (scores > threshold) | bad


# ----------------------------------------------------------------------------- one run

def run_once(series: Series, kind, amplitude, rng) -> dict:
    """Inject, screen, measure: the per-sample outcomes of one repetition."""
    injection = inject(series, kind, amplitude, rng)
    result = screen(series, injection.faulty)
    check = result.results[0]
    flags = result.rejected if series.extra else check.flags
    n = len(flags)
    injected = np.zeros(n, dtype=bool)
    injected[injection.rows] = True
    clean_mask = ~injected
    cf_false = float(flags[clean_mask].mean())
    rows = injection.rows
    detected = flags[rows]
    out = {"rows": len(rows), "clean": int(clean_mask.sum()), "detected": detected,
           "size": injection.size, "bits": injection.bits, "cf_false": int(flags[clean_mask].sum()),
           "tolerance": check.tolerance}
    # Attribution (single-argument faults on a quaternion or a DCM).
    names = series.arguments
    invalid = np.column_stack([check.invalidated[name][rows] for name in names])
    if kind in SINGLE and series.function in ATTRIBUTED:
        alone = invalid[np.arange(len(rows)), injection.target] & (invalid.sum(axis=1) == 1)
        out["attributed_right"] = alone & detected
        out["attributed_all"] = (invalid.sum(axis=1) == len(names)) & detected
    # Restoration of the corrupted argument (restore=True).
    if kind in SINGLE:
        clean_value = series.clean[rows, injection.target]
        restored = np.array([result.clean[names[k]][r] for r, k in zip(rows, injection.target,
                                                                      strict=True)])
        error = np.abs(restored - clean_value) / series.sigma[injection.target]
        how = {(r, c): method for r, c, _, _, method in result.restored}
        methods = np.array([how.get((int(r), names[k]), "") for r, k in
                            zip(rows, injection.target, strict=True)])
        out["restore_error"] = np.where(detected, error, np.nan)
        out["restore_method"] = methods
    # Baselines on the same data.
    cache: dict = {}
    h5 = hampel_flags(series, injection.faulty, 5.0, cache)
    out["hampel5_detected"] = h5[rows]
    out["hampel5_false"] = int(h5[clean_mask].sum())
    scores, bad = ecod_scores(injection.faulty)
    for tag, budget in (("cf", cf_false), ("aim", AIM_FALSE)):
        n_sigma, hflags, ok = hampel_at_budget(series, injection.faulty, clean_mask, budget,
                                               cache)
        out[f"hampel_{tag}_detected"] = hflags[rows]
        out[f"hampel_{tag}_false"] = int(hflags[clean_mask].sum())
        out[f"hampel_{tag}_nsigma"] = (n_sigma, ok)
        eflags = ecod_at_budget(scores, bad, clean_mask, budget)
        out[f"ecod_{tag}_detected"] = eflags[rows]
        out[f"ecod_{tag}_false"] = int(eflags[clean_mask].sum())
    return out


def pct(x) -> float | None:
    x = np.asarray(x, dtype=float)
    return None if x.size == 0 else float(100 * np.mean(x))


def run_series(series: Series, mode: str, rng) -> dict:
    n = len(series.clean)
    per_run = max(1, int(round(FRACTION * n)))
    rows = []
    pooled = {"size": [], "detected": [], "kind": [], "false": 0, "clean": 0,
              "restore_error": [], "restore_method": []}
    bits_out = None
    start = time.perf_counter()
    for kind, amplitude in configurations():
        target = (TARGET_BITS if kind == "bitflip" else TARGET)[mode]
        repeats = max(1, math.ceil(target / per_run))
        runs = [run_once(series, kind, amplitude, rng) for _ in range(repeats)]

        def cat(key, runs=runs):
            return np.concatenate([r[key] for r in runs]) if key in runs[0] else np.zeros(0)

        def total(key, runs=runs):
            return sum(r[key] for r in runs)

        detected = cat("detected")
        injected = int(detected.size)
        clean = total("clean")
        row = {"fault": label(kind, amplitude), "kind": kind, "amplitude": amplitude,
               "repeats": repeats, "injected": injected,
               "detected_pct": pct(detected), "false_pct": 100 * total("cf_false") / clean,
               "hampel5_pct": pct(cat("hampel5_detected")),
               "hampel5_false_pct": 100 * total("hampel5_false") / clean}
        for tag in ("cf", "aim"):
            row[f"hampel_{tag}_pct"] = pct(cat(f"hampel_{tag}_detected"))
            row[f"hampel_{tag}_false_pct"] = 100 * total(f"hampel_{tag}_false") / clean
            row[f"hampel_{tag}_nsigma"] = [r[f"hampel_{tag}_nsigma"][0] for r in runs]
            row[f"hampel_{tag}_budget_met"] = all(r[f"hampel_{tag}_nsigma"][1] for r in runs)
            row[f"ecod_{tag}_pct"] = pct(cat(f"ecod_{tag}_detected"))
            row[f"ecod_{tag}_false_pct"] = 100 * total(f"ecod_{tag}_false") / clean
        tolerance = runs[0]["tolerance"]
        row["tolerance"] = (np.asarray(tolerance, dtype=float).tolist()
                            if tolerance is not None else None)
        if "attributed_right" in runs[0]:
            right, everything = cat("attributed_right"), cat("attributed_all")
            n_detected = int(detected.sum())
            row["attribution_pct"] = (100 * right.sum() / n_detected) if n_detected else None
            row["attributed_all_pct"] = ((100 * everything.sum() / n_detected)
                                         if n_detected else None)
            row["attribution_detected"] = n_detected
            # Neither right nor everything: another argument alone was blamed, so the
            # corrupted value is kept as valid (and a good one restored in its place).
            wrong = detected & ~right & ~everything
            row["attributed_wrong_pct"] = (100 * wrong.sum() / n_detected) if n_detected else None
        if "restore_error" in runs[0]:
            error = cat("restore_error")
            methods = cat("restore_method")
            finite = np.isfinite(error)
            row["restore_median_sigma"] = float(np.median(error[finite])) if finite.any() else None
            row["restore_p95_sigma"] = (float(np.percentile(error[finite], 95))
                                        if finite.any() else None)
            row["restore_unrestored"] = int((detected & ~finite).sum())
            row["restore_methods"] = {str(m): int(np.sum(methods[detected] == m))
                                      for m in np.unique(methods[detected])}
        if kind == "bitflip":
            bits = cat("bits")
            bits_out = {
                "per_bit_pct": {int(b): pct(detected[bits == b]) for b in range(32)},
                "groups": {g: {"n": int(np.isin(bits, list(r)).sum()),
                               "detected_pct": pct(detected[np.isin(bits, list(r))]),
                               "hampel_cf_pct": pct(cat("hampel_cf_detected")[
                                   np.isin(bits, list(r))]),
                               "ecod_cf_pct": pct(cat("ecod_cf_detected")[np.isin(bits, list(r))])}
                           for g, r in BIT_GROUPS.items()}}
        rows.append(row)
        pooled["size"].append(cat("size"))
        pooled["detected"].append(detected)
        pooled["kind"].append(np.full(injected, kind))
        if "restore_error" in runs[0]:
            pooled["restore_error"].append(cat("restore_error")[detected])
            pooled["restore_method"].append(cat("restore_method")[detected])
        pooled["false"] += total("cf_false")
        pooled["clean"] += clean
    elapsed = time.perf_counter() - start
    return {"rows": rows, "bits": bits_out, "summary": summarise(series, rows, pooled),
            "seconds": elapsed}


def summarise(series: Series, rows, pooled) -> dict:
    size = np.concatenate(pooled["size"])
    detected = np.concatenate(pooled["detected"])
    kinds = np.concatenate(pooled["kind"])
    big = size > 5
    visible = ~np.isin(kinds, NORM_BLIND)
    per_type = {}
    for kind in TYPES:
        rates = [r["detected_pct"] for r in rows if r["kind"] == kind and r["injected"]]
        per_type[kind] = float(np.mean(rates)) if rates else None
    reliability = float(np.mean([v for v in per_type.values() if v is not None]))
    false_pct = 100 * pooled["false"] / pooled["clean"]
    summary = {"reliability_pct": reliability, "per_type_pct": per_type,
               "paper": PAPER[series.function],
               "above5_n": int(big.sum()), "above5_detected_pct": pct(detected[big]),
               "above5_visible_n": int((big & visible).sum()),
               "above5_visible_detected_pct": pct(detected[big & visible]),
               "false_pct": false_pct}
    attribution = [(r["attribution_pct"], r["attribution_detected"]) for r in rows
                   if r.get("attribution_pct") is not None]
    if attribution:
        n_detected = sum(n for _, n in attribution)
        summary["attribution_pct"] = sum(p * n for p, n in attribution) / n_detected
        summary["attribution_detected"] = n_detected
        summary["attributed_wrong_pct"] = sum(
            r["attributed_wrong_pct"] * r["attribution_detected"] for r in rows
            if r.get("attribution_pct") is not None) / n_detected
        finite = [(r["attribution_pct"], r["attribution_detected"]) for r in rows
                  if r.get("attribution_pct") is not None and r["kind"] != "drop_nan"]
        summary["attribution_without_nan_pct"] = (sum(p * n for p, n in finite)
                                                  / sum(n for _, n in finite))
    spikes = [(r["amplitude"], r["detected_pct"]) for r in rows if r["kind"] == "spike"]
    reached = [a for a, d in spikes if d is not None and d >= 99.0
               and all(d2 is not None and d2 >= 99.0 for a2, d2 in spikes if a2 >= a)]
    summary["spike_99_sigma"] = min(reached) if reached else None
    restore = None
    if pooled["restore_error"]:
        error = np.concatenate(pooled["restore_error"])
        methods = np.concatenate(pooled["restore_method"])
        finite = np.isfinite(error)
        restore = {"n": int(error.size), "unrestored": int((~finite).sum())}
        for name, pick in (("all", finite), ("own", finite & (methods != "interpolation")),
                           ("interpolation", finite & (methods == "interpolation"))):
            if pick.any():
                restore[name] = {"n": int(pick.sum()),
                                 "median_sigma": float(np.median(error[pick])),
                                 "p95_sigma": float(np.percentile(error[pick], 95))}
        summary["restore"] = restore
    aims = {"detect_above_5_sigma": summary["above5_detected_pct"] is not None
            and summary["above5_detected_pct"] >= 99.0,
            "false_below_0.1": false_pct < 100 * AIM_FALSE}
    if "attribution_pct" in summary:
        aims["attribution_95"] = summary["attribution_pct"] >= 95.0
    if restore and "all" in restore:
        aims["restore_within_noise"] = (restore["all"]["median_sigma"] <= 1.0
                                        and restore["all"]["p95_sigma"] <= 3.0
                                        and restore["unrestored"] == 0)
    summary["aims_met"] = aims
    # Characteristic function vs baselines at the same or lower false rejection.
    cf = np.array([r["detected_pct"] for r in rows])
    for name in ("hampel_cf", "ecod_cf", "hampel_aim", "ecod_aim"):
        other = np.array([r[f"{name}_pct"] for r in rows])
        summary[f"mean_gain_vs_{name}_pts"] = float(np.mean(cf - other))
        summary[f"configs_better_than_{name}"] = int(np.sum(cf > other + 0.5))
        summary[f"configs_worse_than_{name}"] = int(np.sum(cf < other - 0.5))
    return summary


# ----------------------------------------------------------------------------- printing

def cell(value, digits=1, width=6) -> str:
    return f"{'-':>{width}}" if value is None else f"{value:>{width}.{digits}f}"


def print_series(series: Series, out: dict) -> None:
    s = out["summary"]
    n = len(series.clean)
    sig = ", ".join(f"{a} {v:.2g}" for a, v in zip(series.arguments, series.sigma, strict=True)
                    if series.arguments.index(a) in series.corruptible)
    print(f"\n== {series.key}: {series.function}, {n} samples, BUILT FROM REAL DATA: "
          f"{series.source}")
    print(f"   noise σ ({series.sigma_note}): {sig}")
    if series.scatter is not None:
        ratio = np.median(series.scatter[list(series.corruptible)]
                          / series.sigma[list(series.corruptible)])
        print(f"   sample-to-sample scatter (second differences) = {ratio:.3g} σ (median over "
              "arguments)")
    if series.check.get("filter"):
        from boresight.telemetry import functions

        y = functions.unit_vector_sum(series.clean.reshape(n, -1, 3))
        noise = float(d2_sigma(y[:, None])[0])
        step = float(np.median(np.abs(np.diff(y))))
        print(f"   y on the clean series: noise {noise:.2g} (second differences), median step "
              f"|Δy| {step:.2g} a sample = {step / noise:.0f} noise σ: the filter's threshold "
              "includes one local step")
    tol = out["rows"][0]["tolerance"]
    shown = np.round(tol, 12) if tol is not None else "none (a filter)"
    print(f"   tolerance estimated (5 robust σ): {shown}; paper: {PAPER[series.function]}; "
          f"{out['seconds']:.1f} s")
    header = (f"   {'fault':<14}{'n':>6} {'det%':>6} {'false%':>7} {'attr%':>6} {'wrong':>5} "
              f"{'rest σ med/p95':>15} | {'H5 det':>6} {'H5 f%':>6} | {'H≤CF':>6} {'E≤CF':>6} |"
              f" {'H≤.1%':>6} {'E≤.1%':>6}")
    print(header)
    print("   " + "-" * (len(header) - 3))
    for r in out["rows"]:
        restore = ("" if r.get("restore_median_sigma") is None else
                   f"{r['restore_median_sigma']:.2g}/{r['restore_p95_sigma']:.2g}")
        print(f"   {r['fault']:<14}{r['injected']:>6} {cell(r['detected_pct'])} "
              f"{cell(r['false_pct'], 3, 7)} {cell(r.get('attribution_pct'))} "
              f"{cell(r.get('attributed_wrong_pct'), 0, 5)} "
              f"{restore:>15} | {cell(r['hampel5_pct'])} {cell(r['hampel5_false_pct'], 2)} | "
              f"{cell(r['hampel_cf_pct'])} {cell(r['ecod_cf_pct'])} | "
              f"{cell(r['hampel_aim_pct'])} {cell(r['ecod_aim_pct'])}")
    if out["bits"]:
        groups = "; ".join(f"{g}: {cell(v['detected_pct'], 1, 1)} % "
                           f"(H {cell(v['hampel_cf_pct'], 0, 1)}, E {cell(v['ecod_cf_pct'], 0, 1)})"
                           for g, v in out["bits"]["groups"].items())
        print(f"   bit flips by group, detected: {groups}")
    aims = ", ".join(f"{k} {'MET' if v else 'not met'}" for k, v in s["aims_met"].items())
    print(f"   reliability R (mean over fault types of detection) = {s['reliability_pct']:.1f} % "
          f"(paper {s['paper']}); corruptions > 5σ detected {cell(s['above5_detected_pct'], 2, 1)}"
          f" % of {s['above5_n']} ({cell(s['above5_visible_detected_pct'], 2, 1)} % without sign "
          f"flips and swaps); false rejection {s['false_pct']:.3f} %")
    print(f"   spikes detected at >= 99 % from {cell(s['spike_99_sigma'], 0, 1)} σ up")
    if "attribution_pct" in s:
        print(f"   attribution right for {s['attribution_pct']:.1f} % of "
              f"{s['attribution_detected']} detected single-argument corruptions "
              f"({s['attribution_without_nan_pct']:.1f} % without the NaN drops); another "
              f"argument alone blamed (the corrupted value kept) for "
              f"{s['attributed_wrong_pct']:.1f} %")
    if s.get("restore"):
        parts = [f"{name} (n {v['n']}): median {v['median_sigma']:.3g} σ, p95 "
                 f"{v['p95_sigma']:.3g} σ" for name, v in s["restore"].items()
                 if isinstance(v, dict)]
        print("   restoration of the detected single-argument corruptions, |restored - clean|: "
              + "; ".join(parts) + f"; not restored {s['restore']['unrestored']}")
    print("   vs baselines at the same or lower false rejection, mean detection gain (points): "
          f"Hampel {s['mean_gain_vs_hampel_cf_pts']:+.1f}, "
          f"ECOD {s['mean_gain_vs_ecod_cf_pts']:+.1f};"
          f" at ≤ 0.1 %: Hampel {s['mean_gain_vs_hampel_aim_pts']:+.1f}, "
          f"ECOD {s['mean_gain_vs_ecod_aim_pts']:+.1f}")
    print(f"   aims: {aims}")


def restore_cell(s) -> str:
    restore = s.get("restore") or {}
    if "all" not in restore:
        return f"{'-':>15}"
    return f"{restore['all']['median_sigma']:.2g}/{restore['all']['p95_sigma']:.2g}".rjust(15)


def print_overview(series_list, results) -> None:
    print("\n== overview (R = mean over the 8 fault types of the detection rate; >5σ = share "
          "of the corruptions larger than 5 σ rejected, all types / without sign flips and "
          "swaps)")
    header = (f"{'series':<22} {'function':<17} {'R %':>6} {'paper':<26} {'>5σ %':>7} "
              f"{'>5σ vis %':>9} {'false %':>8} {'attr %':>7} {'rest med/p95 σ':>15} "
              f"{'99% at':>7}")
    print(header)
    print("-" * len(header))
    for series in series_list:
        s = results[series.key]["summary"]
        print(f"{series.key:<22} {series.function:<17} {s['reliability_pct']:>6.1f} "
              f"{s['paper']:<26} {cell(s['above5_detected_pct'], 2, 7)} "
              f"{cell(s['above5_visible_detected_pct'], 2, 9)} {s['false_pct']:>8.3f} "
              f"{cell(s.get('attribution_pct'), 1, 7)} "
              f"{restore_cell(s)} {cell(s['spike_99_sigma'], 0, 7)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help=f"first {QUICK_SAMPLES} samples, fewer repetitions")
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--json", metavar="OUT", help="write the results as JSON to OUT")
    parser.add_argument("--only", metavar="KEY", action="append",
                        help="run only the series whose key starts with KEY (repeatable; the "
                             "faults drawn then differ from a whole run's)")
    args = parser.parse_args()
    mode = "quick" if args.quick else "full"
    data = data_dir("bench_telemetry_faults")
    root = data / "telemetry"
    command = (f"BORESIGHT_DATA={data} {sys.executable} bench/bench_telemetry_faults.py"
               + (" --quick" if args.quick else "") + f" --seed {args.seed}"
               + (f" --json {args.json}" if args.json else "")
               + "".join(f" --only {key}" for key in args.only or ()))
    versions = {p: version(p) for p in PACKAGES}
    print(command)
    print("versions: " + ", ".join(f"{p} {v}" for p, v in versions.items()))
    print(f"cores: {os.cpu_count()}; mode {mode}; seed {args.seed}; faults at "
          f"{100 * FRACTION:g} % of the samples per configuration and repetition, about "
          f"{TARGET[mode]} per configuration ({TARGET_BITS[mode]} bit flips)")
    start = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    series_list = build_series(root, args.quick, rng)
    if args.only:
        series_list = [s for s in series_list if s.key.startswith(tuple(args.only))]
    print(f"series built in {time.perf_counter() - start:.1f} s")
    results = {}
    for series in series_list:
        results[series.key] = run_series(series, mode, rng)
        print_series(series, results[series.key])
    print_overview(series_list, results)
    total = time.perf_counter() - start
    print(f"\ntotal {total:.0f} s.  Columns: det% = injected samples flagged by the "
          "characteristic function; false% = samples not injected flagged; attr% = of the "
          "detected single-argument faults, the right argument alone invalidated; wrong = another "
          "argument alone invalidated (the corrupted value kept); rest σ = "
          "|restored - clean| of the corrupted argument in σ (median/95th pct); H5 = per-channel "
          "Hampel at 5σ (det%, false%); H≤CF, E≤CF = Hampel and ECOD at a false rejection no "
          "higher than the characteristic function's; H≤.1%, E≤.1% = at most 0.1 %.")
    if args.json:
        document = {"command": command, "versions": versions, "seed": args.seed, "mode": mode,
                    "fraction": FRACTION, "amplitudes_sigma": list(AMPLITUDES),
                    "seconds": total,
                    "series": {s.key: {"function": s.function, "arguments": list(s.arguments),
                                       "samples": len(s.clean), "source": s.source,
                                       "sigma": s.sigma.tolist(), "sigma_note": s.sigma_note,
                                       **results[s.key]} for s in series_list}}
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(document, handle, indent=1, default=_json_default)
        print(f"JSON written to {args.json}")


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(type(value).__name__)


if __name__ == "__main__":
    main()
