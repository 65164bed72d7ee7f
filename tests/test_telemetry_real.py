"""Screening the real telemetry of ../shared/data/telemetry (its MANIFEST lists what is
known of each file): the acceptance points of the telemetry issue that real data decides."""

import numpy as np
import pytest

from boresight.telemetry.checks import Check
from boresight.telemetry.readers import read_table
from boresight.telemetry.screen import screen_columns

pytestmark = pytest.mark.real_data

OPSSAT_Q = ["CADC1002 - AVG - 1 Non [OPSSAT]", "CADC1003 - AVG - 1 Non [OPSSAT]",
            "CADC1004 - AVG - 1 Non [OPSSAT]", "CADC1005 - AVG - 1 Non [OPSSAT]"]


@pytest.fixture(scope="module")
def opssat(data_dir):
    return read_table(data_dir / "telemetry" / "opssat" / "O_Q_FB_FI_EST.csv")


def test_opssat_every_corrupted_quaternion_is_flagged_and_nothing_else(opssat, report):
    """The MANIFEST: 72 samples have |‖q‖ − 1| > 1e-3 (57 all zero, 15 with the fourth
    component exactly 0); the rest agree with ‖q‖ = 1 to a few 1e-6 (7 printed digits)."""
    q = np.column_stack([opssat.numeric(name) for name in OPSSAT_Q])
    corrupt = np.abs(np.linalg.norm(q, axis=1) - 1) > 1e-3
    assert corrupt.sum() == 72
    time = opssat.numeric(opssat.time_column)
    check = Check("attitude", "quaternion_norm", tuple(OPSSAT_Q), restore=True)
    result = screen_columns(opssat.columns, [check], time=time)
    flags = result.results[0].flags
    zeroed = np.all(q == 0, axis=1)
    lost = corrupt & ~zeroed & (q[:, 3] == 0)
    on_fourth = result.results[0].attributed.get(OPSSAT_Q[3], 0)
    report(f"OPS-SAT quaternion norm: {flags.sum()} of {len(flags)} samples flagged, "
           f"tolerance {result.results[0].tolerance:.2e} on ‖q‖² (estimated: 5 robust σ); "
           f"{int((flags & corrupt).sum())} of the 72 with |‖q‖ − 1| > 1e-3 (target all), "
           f"{int((flags & ~corrupt).sum())} others (target 0); of the {int(lost.sum())} "
           f"with the 4th component lost, {on_fourth} put on it alone (8 before session 16)")
    assert np.array_equal(flags, corrupt)
    assert lost.sum() == 15
    # A component exactly 0 alone is a dropout: it is the culprit while the other three
    # keep the norm and no one of them carries their miss of the prediction as a second
    # fault would (13 of the 15).  Until session 16 the prediction also had to fit the
    # other three, and in fast slews 10 s apart it did for 8.  None is put on another
    # component.  A quaternion restored from its norm is a unit quaternion, and no
    # other argument of an attributed sample was touched.
    assert on_fourth >= 8
    blamed = result.results[0].attributed
    assert all(blamed.get(name, 0) == 0 for name in OPSSAT_Q[:3])
    restored = np.column_stack([result.clean[name] for name in OPSSAT_Q])
    alone = lost & ~result.results[0].invalidated[OPSSAT_Q[0]]
    assert np.all(np.abs(np.linalg.norm(restored[alone], axis=1) - 1) < 1e-5)
    assert np.array_equal(restored[alone, :3], q[alone, :3])


def test_px4_attitude_quaternions_are_clean(data_dir, report):
    """The MANIFEST: ‖q‖ = 1 to 1e-6 throughout this real flight; the issue: under 0.1 %
    of the samples of a clean segment flagged."""
    table = read_table(data_dir / "telemetry" / "px4" / "sample.ulg",
                       topics=["vehicle_attitude"])
    names = tuple(f"vehicle_attitude.q[{k}]" for k in range(4))
    result = screen_columns(table.columns, [Check("attitude", "quaternion_norm", names)],
                            time=table.time)
    flagged = result.results[0].flags
    continuity = screen_columns(table.columns, [Check("c", "quaternion_continuity", names)],
                                time=table.time).results[0].flags
    report(f"PX4 vehicle_attitude: {flagged.sum()} of {len(flagged)} quaternions flagged "
           f"({100 * flagged.mean():.3f} %, target < 0.1 %), tolerance "
           f"{result.results[0].tolerance:.1e} on ‖q‖²; by quaternion_continuity (beyond "
           f"the paper, 5 local σ) {continuity.sum()} ({100 * continuity.mean():.3f} %)")
    assert flagged.mean() < 1e-3
    assert continuity.mean() < 5e-3  # what it reaches on a real flight's manoeuvres


@pytest.fixture(scope="module")
def hedy(data_dir):
    return read_table(data_dir / "telemetry" / "rocket_hedy" / "imu.csv")


# The flight from flightInfo.csv: ignition at t ≈ −0.7 s, burnout at 6-8 s, apogee
# (5.2 km) and parachute at 37-40 s, landing at 245 s.  The clean segments are the
# coast and the descent, away from the real transients of ignition, burnout and
# deployment.
HEDY_CLEAN = ((10.0, 36.0), (60.0, 244.0))


@pytest.mark.parametrize("sensor", [("Ax", "Ay", "Az"), ("Gx", "Gy", "Gz")])
def test_hedy_rocket_imu_clean_segments(hedy, sensor, report):
    """The magnitude of the accelerometer and of the gyro of the real 100 Hz flight,
    screened as the paper's fast parameters (the "fast" preset: a spike must jump out
    and back by 5 local typical differences), on its clean segments: under 0.1 %
    flagged is the target (0.39 % with one σ for the whole flight: the vibration
    bursts).  (Detection on this flight is measured by the fault benchmark, with the
    paper's function (4) in the boost.)"""
    time = hedy.numeric("ts")
    clean = np.zeros(len(time), bool)
    for low, high in HEDY_CLEAN:
        clean |= (time >= low) & (time < high)
    shares = {}
    for preset in ("fast", "slow", "signal"):
        check = Check("imu", "sum_of_squares", sensor, filter=preset)
        flags = screen_columns(hedy.columns, [check], time=time).results[0].flags
        shares[preset] = flags[clean].mean()
    report(f"Hedy rocket {sensor[0][0]} magnitude on its clean segments ({clean.sum()} "
           f"samples): {100 * shares['fast']:.3f} % flagged with the 'fast' preset (target "
           f"< 0.1 %; 'slow' {100 * shares['slow']:.3f} %, 'signal' "
           f"{100 * shares['signal']:.3f} %)")
    assert shares["fast"] < 1e-3  # the target
