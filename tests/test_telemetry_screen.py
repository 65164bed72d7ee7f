"""The screening driver: checks in order, invalidation, attribution and restoration, on
telemetry built from exact rotations with noise and injected corruptions."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from boresight.errors import InputError
from boresight.telemetry.checks import Check, parse_check
from boresight.telemetry.screen import screen_columns

NOISE = 1e-6


def _slew(n, seed):
    """A smooth attitude history: a rotation about a slowly turning axis, as quaternions
    (scalar last, scipy's order) and direction-cosine matrices, with noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=np.float64)
    rotvec = np.column_stack([0.3 * np.sin(t / 500), 0.2 * np.cos(t / 700), 1e-3 * t])
    rotation = Rotation.from_rotvec(rotvec)
    q = rotation.as_quat() + rng.normal(scale=NOISE, size=(n, 4))
    m = rotation.as_matrix() + rng.normal(scale=NOISE, size=(n, 3, 3))
    return t, q, m


def _columns(q=None, m=None):
    columns = {}
    if q is not None:
        columns.update({f"q{k}": q[:, k].copy() for k in range(4)})
    if m is not None:
        columns.update({f"m{i + 1}{j + 1}": m[:, i, j].copy() for i in range(3) for j in range(3)})
    return columns


DCM = [f"m{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
QUATERNION = ["q0", "q1", "q2", "q3"]


def test_one_corrupted_dcm_element_is_found_and_restored_from_its_cofactor():
    n = 20_000
    t, _, m = _slew(n, seed=1)
    rng = np.random.default_rng(2)
    rows = rng.choice(n, 200, replace=False)
    elements = rng.integers(0, 9, 200)
    truth = m.copy()
    corrupted = m.copy()
    corrupted[rows, elements // 3, elements % 3] += rng.choice([-1, 1], 200) * rng.uniform(
        0.01, 0.5, 200)
    columns = _columns(m=corrupted)
    before = {k: v.copy() for k, v in columns.items()}
    check = Check("dcm", "dcm_total", tuple(DCM), restore=True)
    result = screen_columns(columns, [check], time=t)
    flags = result.results[0].flags
    # A change that keeps the row's norm (δ ≈ −2·m_ij, nearly a sign flip) is invisible
    # to any sum of squares; every other corruption is flagged, and nothing else.
    change = np.abs(np.sum(corrupted[rows] ** 2, axis=2) - np.sum(m[rows] ** 2, axis=2))
    visible = rows[change.max(axis=1) > 1e-4]
    assert set(visible) <= set(np.flatnonzero(flags)) <= set(rows)
    assert len(visible) >= 190
    # Attribution: the corrupted element alone is invalidated, the other eight kept.
    invalidated = result.results[0].invalidated
    for row, element in zip(rows, elements, strict=True):
        if row not in visible:
            continue
        assert [invalidated[name][row] for name in DCM] == [k == element for k in range(9)]
    # Restored from the cofactor, to the noise: the noise of two 2×2 products.
    restored = np.stack([result.clean[name] for name in DCM], axis=1).reshape(n, 3, 3)
    seen = np.isin(rows, visible)
    error = np.abs(restored - truth)[rows[seen], elements[seen] // 3, elements[seen] % 3]
    assert np.max(error) < 10 * NOISE
    assert {method for *_, method in result.restored} == {"dcm_cofactor"}
    assert all(np.array_equal(columns[k], before[k]) for k in columns)  # input untouched


def test_one_corrupted_quaternion_component_is_found_by_continuity_and_restored():
    n = 20_000
    t, q, _ = _slew(n, seed=3)
    rng = np.random.default_rng(4)
    rows = rng.choice(np.arange(5, n - 5), 100, replace=False)
    component = rng.integers(0, 4, 100)
    corrupted = q.copy()
    corrupted[rows, component] = 0.0  # a lost component, as in the OPS-SAT telemetry
    kept = np.abs(q[rows, component]) > 0.05  # a component already near 0 hardly changes
    check = Check("attitude", "quaternion_norm", tuple(QUATERNION), restore=True)
    result = screen_columns(_columns(q=corrupted), [check], time=t)
    flags = result.results[0].flags
    assert set(rows[kept]) <= set(np.flatnonzero(flags)) <= set(rows)
    invalidated = result.results[0].invalidated
    right = [all(invalidated[QUATERNION[k]][row] == (k == c) for k in range(4))
             for row, c in zip(rows[kept], component[kept], strict=True)]
    assert np.mean(right) >= 0.95  # the attribution target
    restored = np.column_stack([result.clean[name] for name in QUATERNION])
    error = np.abs(restored - q)[rows[kept], component[kept]]
    assert np.median(error) < 5 * NOISE
    assert np.mean(error < 1e-4) >= 0.95


def test_jittered_sampling_does_not_pass_for_noise():
    """A 40°/s slew sampled at PX4's alternating 8 and 12 ms, float32 words: 1000 σ
    spikes on one component are named and restored.  The prediction's scatter comes from
    its neighbours' residuals under the same predictors, with Lagrange weights on their
    own times; with the evenly spaced weights used before, the steps' unevenness made
    a scatter of 6,500 σ there and 5 % of these spikes were attributed."""
    from boresight.telemetry.restore import quaternion_attribution

    rng = np.random.default_rng(4)
    n, sigma = 4000, 4.5e-8
    t = np.cumsum(np.where(np.arange(n) % 2, 0.012, 0.008))
    axis = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    angle = np.radians(40.0) * t + 0.2 * np.sin(np.pi * t)
    q = np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis])
    q = (q + rng.normal(0, sigma, q.shape)).astype(np.float32).astype(np.float64)
    rows = rng.choice(np.arange(30, n - 30), 40, replace=False)
    component = rng.integers(0, 4, len(rows))
    corrupted = q.copy()
    corrupted[rows, component] += 1000 * sigma * rng.choice([-1, 1], len(rows))
    flagged = np.zeros(n, dtype=bool)
    flagged[rows] = True
    culprit, _, scatter = quaternion_attribution(corrupted, t, flagged)
    assert np.median(scatter) < 5 * sigma
    assert np.mean(culprit[rows] == component) >= 0.95
    check = Check("attitude", "quaternion_norm", tuple(QUATERNION), restore=True)
    result = screen_columns(_columns(q=corrupted), [check], time=t)
    restored = np.column_stack([result.clean[name] for name in QUATERNION])
    error = np.abs(restored - q)[rows, component]
    assert np.median(error) < 3 * sigma


def _corrupted_quaternions(seed, count, fault, replace=False, n=20_000):
    """A noisy slew with ``count`` components corrupted by ``fault(rows, component, rng)``
    (added, or put in their place with ``replace``), screened by the norm with restore."""
    t, q, _ = _slew(n, seed=seed)
    rng = np.random.default_rng(seed + 1)
    rows = np.sort(rng.choice(np.arange(5, n - 5), count, replace=False))
    component = rng.integers(0, 4, count)
    corrupted = q.copy()
    value = fault(rows, component, rng)
    corrupted[rows, component] = value if replace else corrupted[rows, component] + value
    check = Check("attitude", "quaternion_norm", tuple(QUATERNION), restore=True)
    return q, rows, component, screen_columns(_columns(q=corrupted), [check],
                                              time=t).results[0]


def test_spikes_on_any_component_are_attributed_and_restored_within_the_noise():
    """Spikes of 30–300 σ on any component of a smoothly slewing, noisy quaternion: the
    norm flags those it sees, continuity and the norm together name the component
    (each candidate replaced from the norm, the one that fits its prediction), and the
    restored value, the norm's and the prediction's weighted by how well each is known,
    is within the noise: a small component is known from its neighbours, a large one
    from the norm."""
    def spike(rows, component, rng):
        return rng.choice([-1, 1], len(rows)) * rng.uniform(30, 300, len(rows)) * NOISE

    q, rows, component, result = _corrupted_quaternions(8, 200, spike)
    seen = rows[result.flags[rows]]
    assert len(seen) >= 100
    culprit = dict(zip(rows, component, strict=True))
    right = np.mean([result.culprit[row] == culprit[row] for row in seen])
    assert right >= 0.95  # the attribution target
    assert result.flags.sum() == len(seen)  # nothing else flagged
    restored = np.array([result.after[QUATERNION[culprit[row]]][row] for row in seen])
    error = np.abs(restored - np.array([q[row, culprit[row]] for row in seen])) / NOISE
    assert np.median(error) <= 1.5 and np.percentile(error, 95) <= 4.0


def test_a_lost_component_comes_back_from_the_norm():
    """A component lost as NaN is the culprit by itself, and the norm (with the sign of
    its prediction) gives it back: within the noise where it is large, where the norm
    knows it best."""
    q, rows, component, result = _corrupted_quaternions(10, 100, lambda *_: np.nan,
                                                        replace=True)
    assert np.array_equal(np.flatnonzero(result.flags), rows)
    assert np.array_equal(result.culprit[rows], component)
    large = np.abs(q[rows, component]) > 0.3
    restored = np.array([result.after[QUATERNION[k]][row] for row, k in
                         zip(rows, component, strict=True)])
    error = np.abs(restored - q[rows, component]) / NOISE
    assert large.sum() >= 30 and np.percentile(error[large], 95) <= 3.0


def test_a_component_lost_where_the_attitude_jumps_is_still_named_and_restored():
    """Where the attitude estimate jumps between samples (an update: 3 mrad, thousands
    of σ), the prediction from the neighbours misses the lost sample's other three
    components by far more than its scatter, and a rule that needs the prediction to
    fit them names none.  A component lost alone is the culprit while the other three
    keep the norm and no one of them carries the miss as a second fault would (nine
    tenths of it): most samples here (86 %), none blamed wrongly.  Its value comes from
    the norm, the prediction, trusted as much less there, giving its sign: within the
    noise where the component is large."""
    n = 5000
    t = np.arange(n, dtype=np.float64)
    rng = np.random.default_rng(22)
    rows = np.sort(rng.choice(np.arange(10, n - 10, 10), 50, replace=False))
    component = rng.integers(0, 4, len(rows))
    jumps = np.zeros((n, 3))
    jumps[rows] = rng.normal(0, 3e-3 / np.sqrt(3), (len(rows), 3))
    rotvec = np.cumsum(jumps, axis=0) + np.column_stack(
        [0.3 * np.sin(t / 500), 0.2 * np.cos(t / 700), 1e-3 * t])
    q = Rotation.from_rotvec(rotvec).as_quat() + rng.normal(scale=NOISE, size=(n, 4))
    corrupted = q.copy()
    corrupted[rows, component] = np.nan
    check = Check("attitude", "quaternion_norm", tuple(QUATERNION), restore=True)
    result = screen_columns(_columns(q=corrupted), [check], time=t).results[0]
    assert np.array_equal(np.flatnonzero(result.flags), rows)
    named = result.culprit[rows] == component
    assert np.all(named | (result.culprit[rows] == -1))  # never another component
    assert named.mean() >= 0.8
    restored = np.array([result.after[QUATERNION[k]][row]
                         for row, k in zip(rows, component, strict=True)])
    error = np.abs(restored - q[rows, component]) / NOISE
    large = named & (np.abs(q[rows, component]) > 0.3)
    assert large.sum() >= 15
    assert np.median(error[large]) <= 2.0 and np.percentile(error[large], 95) <= 4.0


def test_a_lost_component_beside_a_second_fault_is_not_blamed_alone():
    """A component lost (NaN) in a sample whose other components keep the norm, but one
    of which is off by 300 σ (a second fault that lowers the norm): the lost one alone
    must not be blamed, which would restore it from a corrupted norm and keep the bad
    component; the whole sample is invalidated instead."""
    n = 20_000
    t, q, _ = _slew(n, seed=30)
    rng = np.random.default_rng(31)
    rows = np.sort(rng.choice(np.arange(5, n - 5), 100, replace=False))
    lost = rng.integers(0, 4, len(rows))
    other = (lost + rng.integers(1, 4, len(rows))) % 4
    corrupted = q.copy()
    corrupted[rows, lost] = np.nan
    corrupted[rows, other] -= np.sign(q[rows, other]) * np.minimum(300 * NOISE,
                                                                   np.abs(q[rows, other]))
    check = Check("attitude", "quaternion_norm", tuple(QUATERNION), restore=True)
    result = screen_columns(_columns(q=corrupted), [check], time=t).results[0]
    assert result.flags[rows].all()
    assert (result.culprit[rows] == -1).all()
    assert all(result.invalidated[name][rows].all() for name in QUATERNION)

def test_a_flagged_sample_without_attribution_invalidates_every_argument():
    n = 1000
    t, q, _ = _slew(n, seed=5)
    corrupted = q.copy()
    corrupted[500] = 0.0  # a zeroed record: every component at once
    result = screen_columns(_columns(q=corrupted), [Check("a", "quaternion_norm",
                                                          tuple(QUATERNION))], time=t)
    assert np.flatnonzero(result.rejected).tolist() == [500]
    assert all(np.isnan(result.clean[name][500]) for name in QUATERNION)
    assert all(np.isfinite(result.clean[name][:500]).all() for name in QUATERNION)


def test_thrust_axis_uses_the_screened_dcm_and_filters_axis_by_axis():
    n = 5000
    t, _, m = _slew(n, seed=6)
    rng = np.random.default_rng(7)
    a = 30.0 * m[:, 0, :] + rng.normal(scale=1e-4, size=(n, 3))  # along the first row
    spikes = rng.choice(n, 40, replace=False)
    a[spikes, rng.integers(0, 3, 40)] += 3.0
    columns = {**_columns(m=m), "a1": a[:, 0], "a2": a[:, 1], "a3": a[:, 2]}
    # Δ_i of (4) set as the paper sets it, from the errors (here 1e-4/30 per component,
    # times 30 for margin): the noise of a_i/|a| changes with the direction, so a single
    # robust σ over a slew is not its noise.
    checks = [Check("dcm", "dcm_total", tuple(DCM)),
              Check("thrust", "thrust_axis", ("a1", "a2", "a3", "m11", "m12", "m13"),
                    tolerance=1e-4)]
    result = screen_columns(columns, checks, time=t)
    assert set(np.flatnonzero(result.results[1].flags)) == set(spikes)
    assert len(result.results[1].tolerance) == 3  # one Δ per axis, as (4) has


def test_the_matched_cofactor_test_finds_small_single_element_faults(report):
    """Faults of 8 σ on one element each, in Gaussian noise: the cofactor window alone
    (Δ set to its own estimate, which turns the matched test off) sees fewer than
    half; with the matched test most are found, and no valid sample is lost."""
    n = 20_000
    t, _, m = _slew(n, seed=12)
    rng = np.random.default_rng(13)
    rows = rng.choice(np.arange(5, n - 5), 60, replace=False)
    elements = rng.integers(0, 9, 60)
    faulty = m.reshape(n, 9).copy()
    faulty[rows, elements] += 8 * NOISE * rng.choice([-1.0, 1.0], 60)
    columns = _columns(m=faulty.reshape(n, 3, 3))
    matched = screen_columns(columns, [Check("c", "dcm_cofactor", tuple(DCM))], time=t)
    window = matched.results[0].tolerance
    alone = screen_columns(columns, [Check("c", "dcm_cofactor", tuple(DCM),
                                           tolerance=max(window))], time=t)
    valid = np.ones(n, dtype=bool)
    valid[rows] = False
    found, found_alone = matched.rejected[rows].mean(), alone.rejected[rows].mean()
    report(f"dcm_cofactor, 8 σ single-element faults: {found:.0%} found with the matched "
           f"test, {found_alone:.0%} by the window alone; {matched.rejected[valid].mean():.3%}"
           " of the valid samples lost")
    assert found >= 0.75 and found_alone <= 0.6 and found >= found_alone + 0.25
    assert matched.rejected[valid].mean() <= 1e-3
    assert len(matched.results[0].scales["matched_sigma"]) == 9


THRUST = ("a1", "a2", "a3", "m11", "m12", "m13")


def _thrust_columns(a, m1):
    """The columns of (4): the apparent acceleration and the DCM's first row."""
    return dict(zip(THRUST, np.column_stack([a, m1]).T, strict=True))


def _window_and_filter(columns, spikes, filter_):
    """(4) screened with its window and with ``filter_``, and which samples are valid."""
    window = screen_columns(columns, [Check("t", "thrust_axis", THRUST)]).results[0]
    other = screen_columns(columns, [Check("t", "thrust_axis", THRUST,
                                           filter=filter_)]).results[0]
    valid = np.ones(len(window.flags), dtype=bool)
    valid[spikes] = False
    return window, other, valid


def test_a_local_window_keeps_bursts_of_vibration_and_rejects_the_spikes(report):
    """(4) under thrust with a noise that swells tenfold and back every 2,000 samples:
    a window from the whole series' robust σ rejects the loud stretches; the local
    window (``filter = "local"``) keeps them and still finds every spike."""
    n = 20_000
    rng = np.random.default_rng(11)
    m1 = np.tile([0.0, 0.0, 1.0], (n, 1))
    scale = 1e-3 * 10.0 ** (0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / 2000))
    a = 60.0 * m1 + rng.normal(size=(n, 3)) * scale[:, None]
    spikes = rng.choice(n, 40, replace=False)
    a[spikes, rng.integers(0, 2, 40)] += 0.5  # transverse: 50 σ at the loudest
    columns = _thrust_columns(a, m1)
    fixed, local, valid = _window_and_filter(columns, spikes, "local")
    assert local.flags[spikes].all() and fixed.flags[spikes].all()
    lost_fixed, lost_local = fixed.flags[valid].mean(), local.flags[valid].mean()
    report(f"thrust_axis, noise swelling tenfold: {lost_fixed:.2%} of the valid samples lost "
           f"with one window per axis, {lost_local:.2%} with filter = 'local'; 40/40 spikes "
           "found by both")
    assert lost_fixed > 0.02  # the loud stretches, with one window
    # The local scale, a median of 31 samples, is itself uncertain by some 20 %, which a
    # 5 σ window pays for with about 0.1 % of the samples per axis.
    assert lost_local < 0.006 and lost_local < lost_fixed / 5
    assert len(local.tolerance) == 3  # the median half-width, per axis
    with pytest.raises(InputError, match="drop tolerance"):
        screen_columns(columns, [Check("t", "thrust_axis", THRUST, tolerance=1e-3,
                                       filter="local")])


def test_the_smooth_filter_sees_spikes_under_a_wandering_thrust_direction(report):
    """(4) while the thrust direction wanders by 0.02 rad, 70 times the noise of a/|a|:
    a window wide enough for the wander passes 10 σ transverse spikes, the smooth
    filter (each component against the cubic through its neighbours) finds them, and
    loses no valid sample."""
    n = 5_000
    rng = np.random.default_rng(12)
    angle = 0.02 * np.sin(2 * np.pi * np.arange(n) / 600)
    a = 30.0 * np.column_stack([np.sin(angle), np.zeros(n), np.cos(angle)])
    a += rng.normal(0.0, 0.01, (n, 3))  # σ/|a| = 3.3e-4
    m1 = np.tile([0.0, 0.0, 1.0], (n, 1))
    spikes = np.sort(rng.choice(np.arange(10, n - 10), 50, replace=False))
    a[spikes, 0] += rng.choice([-0.1, 0.1], 50)  # 10 σ, across the axis, along the wander
    window, smooth, valid = _window_and_filter(_thrust_columns(a, m1), spikes, "smooth")
    report(f"thrust_axis, direction wandering 70 σ: 10 σ spikes found "
           f"{window.flags[spikes].mean():.0%} with the window, "
           f"{smooth.flags[spikes].mean():.0%} with filter = 'smooth'; valid lost "
           f"{window.flags[valid].mean():.3%} / {smooth.flags[valid].mean():.3%}")
    assert window.flags[spikes].mean() < 0.1
    assert smooth.flags[spikes].mean() >= 0.95
    assert smooth.flags[valid].mean() < 1e-3


def test_checks_are_refused_with_a_message_that_says_what_to_fix():
    with pytest.raises(InputError, match="quaternion_norm takes 4 arguments"):
        parse_check({"name": "a", "function": "quaternion_norm", "arguments": ["q0", "q1"]})
    with pytest.raises(InputError, match="not one of"):
        parse_check({"name": "a", "function": "norm", "arguments": ["x", "y"]})
    with pytest.raises(InputError, match="not among the arguments"):
        parse_check({"name": "a", "function": "expression", "arguments": ["x"],
                     "expression": "x + y"})
    with pytest.raises(InputError, match="only numbers"):
        parse_check({"name": "a", "function": "expression", "arguments": ["x"],
                     "expression": "__import__('os')"})
    with pytest.raises(InputError, match="no column 'q9'"):
        screen_columns({"q0": np.ones(3)}, [Check("a", "sin_cos", ("q0", "q9"))])
    with pytest.raises(InputError, match="no known constant"):
        screen_columns({"x": np.ones(3), "y": np.ones(3)},
                       [Check("a", "sum_of_squares", ("x", "y"))])
    # A Check made in Python is held to the file's rules (it had raised KeyError later).
    with pytest.raises(InputError, match="Check 'a' \\(a\\): function 'norm' is not one of"):
        Check("a", "norm", ("x", "y"))
    with pytest.raises(InputError, match="takes 4 arguments"):
        Check("a", "quaternion_norm", ("q0", "q1"))
    with pytest.raises(InputError, match="n_sigma must be a positive number"):
        Check("a", "sin_cos", ("s", "c"), n_sigma=0)
    with pytest.raises(InputError, match="time has shape \\(2,\\) for 3 samples"):
        screen_columns({"s": np.zeros(3), "c": np.ones(3)}, [Check("a", "sin_cos", ("s", "c"))],
                       time=[0.0, 1.0])


def test_the_cofactor_check_sees_sign_flips_and_swaps_that_no_norm_sees():
    """Beyond the paper: m_ij − C_ij = 0 for a proper rotation.  A sign flip of one
    element and a swap of two keep every row and column norm (and (2)) but not that."""
    n = 5000
    t, _, m = _slew(n, seed=8)
    rng = np.random.default_rng(9)
    flips = rng.choice(np.arange(0, n, 2), 50, replace=False)
    element = rng.integers(0, 9, 50)
    corrupted = m.copy()
    corrupted[flips, element // 3, element % 3] *= -1
    swaps = rng.choice(np.arange(1, n, 2), 50, replace=False)
    corrupted[swaps, 0, 1], corrupted[swaps, 1, 0] = m[swaps, 1, 0], m[swaps, 0, 1]
    visible_flip = np.abs(m[flips, element // 3, element % 3]) > 0.01
    visible_swap = np.abs(m[swaps, 0, 1] - m[swaps, 1, 0]) > 0.01
    checks = [Check("norms", "dcm_total", tuple(DCM)),
              Check("cofactor", "dcm_cofactor", tuple(DCM), restore=True)]
    result = screen_columns(_columns(m=corrupted), checks, time=t)
    norms, cofactor = result.results[0].flags, result.results[1].flags
    assert norms.sum() == 0  # invisible to the paper's (2)
    assert cofactor[flips[visible_flip]].all() and cofactor[swaps[visible_swap]].all()
    assert not cofactor[np.setdiff1d(np.arange(n), np.r_[flips, swaps])].any()
    # A sign flip is one element: found and restored from its cofactor.
    invalidated = result.results[1].invalidated
    right = [all(invalidated[DCM[k]][row] == (k == e) for k in range(9))
             for row, e in zip(flips[visible_flip], element[visible_flip], strict=True)]
    assert np.mean(right) >= 0.95
    restored = np.stack([result.clean[name] for name in DCM], axis=1).reshape(n, 3, 3)
    rows = flips[visible_flip]
    assert np.max(np.abs(restored[rows] - m[rows])) < 10 * NOISE


def test_a_zeroed_dcm_record_is_flagged_by_the_cofactor_check():
    """m = cof(m) holds for rotations and for the zero matrix alone: the check flags a
    zeroed record (every element invalidated), and no valid one."""
    n = 2000
    t, _, m = _slew(n, seed=12)
    rows = np.random.default_rng(13).choice(n, 20, replace=False)
    corrupted = m.copy()
    corrupted[rows] = 0.0
    result = screen_columns(_columns(m=corrupted),
                            [Check("cofactor", "dcm_cofactor", tuple(DCM))], time=t)
    check = result.results[0]
    assert np.array_equal(np.flatnonzero(check.flags), np.sort(rows))
    assert all(check.invalidated[name][rows].all() for name in DCM)


def test_quaternion_continuity_sees_flipped_components_that_the_norm_cannot():
    """A component whose sign flipped keeps the norm; the continuity of the attitude
    (beyond the paper) flags it, blames it alone and restores it (by interpolation).
    A swap of two components is flagged and left unattributed.  Under 0.1 % of the
    valid samples are flagged, and a whole-quaternion sign change (the same rotation)
    is not a fault."""
    n = 20_000
    t, q, _ = _slew(n, seed=5)
    rng = np.random.default_rng(6)
    rows = rng.choice(np.arange(5, n - 5), 200, replace=False)
    flipped, swapped = rows[:100], rows[100:]
    component = rng.integers(0, 4, 100)
    corrupted = q.copy()
    corrupted[flipped, component] *= -1.0
    corrupted[swapped] = corrupted[swapped][:, [1, 0, 2, 3]]
    corrupted[n // 2:] *= -1.0  # the other hemisphere from here on: not a fault
    # Only what moves the attitude by well over its step between samples is visible.
    visible_flip = np.abs(q[flipped, component]) > 0.01
    visible_swap = np.abs(q[swapped, 0] - q[swapped, 1]) > 0.01
    norm = screen_columns(_columns(q=corrupted),
                          [Check("n", "quaternion_norm", tuple(QUATERNION))], time=t)
    assert not norm.results[0].flags[rows].any()  # the paper's invariant is blind here
    check = Check("c", "quaternion_continuity", tuple(QUATERNION), restore=True)
    result = screen_columns(_columns(q=corrupted), [check], time=t).results[0]
    flags = result.flags
    assert flags[flipped[visible_flip]].all() and flags[swapped[visible_swap]].all()
    valid = np.ones(n, dtype=bool)
    valid[rows] = False
    # The budget of valid samples lost: 0.1 %.  (Those lost sit between two
    # faults, where each neighbour's half error adds up; 1 % of the samples are faults.)
    assert flags[valid].mean() < 1e-3
    right = [all(result.invalidated[QUATERNION[k]][row] == (k == c) for k in range(4))
             for row, c in zip(flipped[visible_flip], component[visible_flip], strict=True)]
    assert np.mean(right) >= 0.95
    assert all(all(result.invalidated[name][row] for name in QUATERNION)
               for row in swapped[visible_swap])
    restored = np.column_stack([result.after[name] for name in QUATERNION])
    sign = np.where(np.arange(n) >= n // 2, -1.0, 1.0)[:, None]
    fixed = flipped[visible_flip][np.array(right)]
    error = np.abs(restored[fixed] - sign[fixed] * q[fixed]).max(axis=1)
    assert np.median(error) < 20 * NOISE


def test_continuity_blames_a_lost_component_alone_and_the_norm_gives_it_back():
    """A component lost as NaN is put on that component alone by the continuity check
    too (it had invalidated the whole sample), also across a whole-quaternion sign
    change, and is restored from the norm with the sign of its prediction: within the
    noise.  Two components lost at once are left unattributed."""
    n = 20_000
    t, q, _ = _slew(n, seed=10)
    rng = np.random.default_rng(11)
    rows = np.sort(rng.choice(np.arange(5, n - 5), 120, replace=False))
    single, double = rows[:100], rows[100:]
    component = rng.integers(0, 4, len(single))
    corrupted = q.copy()
    corrupted[n // 2:] *= -1.0  # the other hemisphere from here on: not a fault
    corrupted[single, component] = np.nan
    corrupted[double, :2] = np.nan
    check = Check("c", "quaternion_continuity", tuple(QUATERNION), restore=True)
    result = screen_columns(_columns(q=corrupted), [check], time=t).results[0]
    assert result.flags[rows].all()
    assert np.array_equal(result.culprit[single], component)
    assert (result.culprit[double] == -1).all()
    sign = np.where(single >= n // 2, -1.0, 1.0)
    restored = np.array([result.after[QUATERNION[k]][row]
                         for row, k in zip(single, component, strict=True)])
    error = np.abs(restored - sign * q[single, component]) / NOISE
    assert np.median(error) <= 1.5 and np.percentile(error, 95) <= 4.0


def test_a_zeroed_position_and_gravity_record_is_flagged_by_the_meridian_check():
    """Formula (3) is r_x·g_y − r_y·g_x = 0, which a zeroed record (r = g = 0, or either
    alone) satisfies exactly: such a record is flagged as one the invariant cannot see,
    and nothing else is."""
    rng = np.random.default_rng(12)
    n = 5_000
    angle = np.linspace(0.0, 4.0 * np.pi, n)
    r = 6.9e6 * np.column_stack([np.cos(angle), np.sin(angle), 0.3 * np.sin(angle / 2)])
    g = -3.986e14 * r / np.linalg.norm(r, axis=1, keepdims=True) ** 3
    r += rng.normal(0.0, 5.0, r.shape)
    g += rng.normal(0.0, 1e-5, g.shape)
    zeroed = np.array([100, 2_000, 4_321])
    r[zeroed[:2]] = 0.0
    g[zeroed[1:]] = 0.0
    names = ("rx", "ry", "rz", "gx", "gy", "gz")
    columns = {name: values for name, values in zip(names, np.column_stack([r, g]).T,
                                                     strict=True)}
    check = Check("meridian", "gravity_meridian", names)
    result = screen_columns(columns, [check]).results[0]
    assert np.array_equal(np.flatnonzero(result.flags), zeroed)
    assert all(result.invalidated[name][zeroed].all() for name in names)


def test_the_unit_vector_sum_of_r_and_g_sees_the_axis_that_the_meridian_check_cannot():
    """In geocentric axes formula (3), r_x·g_y − r_y·g_x = 0, has no r_z or g_z in it.
    Formula (1) over the same r and g (two nearly opposite unit vectors, whose summed
    projections are near 0 and smooth; the J2 field tilts g off −r by up to 1e-3 rad)
    sees them: screened beside (3), spikes of 200-2,000 σ on r_z and g_z are flagged,
    under 0.1 % of the valid samples with them."""
    rng = np.random.default_rng(13)
    n = 6_000  # 1 Hz, an inclined orbit (about a revolution)
    t = np.arange(n, dtype=np.float64)
    u = 2 * np.pi * t / 5_800.0
    inclination = np.radians(51.6)
    r = 6.9e6 * np.column_stack([np.cos(u), np.sin(u) * np.cos(inclination),
                                 np.sin(u) * np.sin(inclination)])
    mu, j2, radius = 3.986004418e14, 1.08263e-3, 6.378137e6
    norm = np.linalg.norm(r, axis=1)
    z2 = (r[:, 2] / norm) ** 2
    factor = 1.5 * j2 * (radius / norm) ** 2
    g = -mu * r / norm[:, None] ** 3 * np.column_stack([1 + factor * (1 - 5 * z2),
                                                        1 + factor * (1 - 5 * z2),
                                                        1 + factor * (3 - 5 * z2)])
    sigma_r, sigma_g = 5.0, 1e-5
    r += rng.normal(0.0, sigma_r, r.shape)
    g += rng.normal(0.0, sigma_g, g.shape)
    rows = rng.choice(np.arange(3, n - 3), 60, replace=False)
    on_r, on_g = rows[:30], rows[30:]
    size = rng.choice([-1.0, 1.0], 60) * rng.uniform(200.0, 2_000.0, 60)
    r[on_r, 2] += size[:30] * sigma_r
    g[on_g, 2] += size[30:] * sigma_g
    names = ("rx", "ry", "rz", "gx", "gy", "gz")
    columns = dict(zip(names, np.column_stack([r, g]).T, strict=True))
    meridian = Check("meridian", "gravity_meridian", names)
    unit_vectors = Check("unit-vectors", "unit_vector_sum", names, filter="smooth")
    result = screen_columns(columns, [meridian, unit_vectors], time=t)
    assert not result.results[0].flags[rows].any()  # (3) is blind to the z axis
    caught = result.rejected[rows]
    valid = np.ones(n, dtype=bool)
    valid[rows] = False
    assert caught.mean() >= 0.95, f"{caught.sum()} of {len(rows)} flagged"
    assert result.rejected[valid].mean() < 1e-3
