"""The rule A(y) of paper 001 on synthetic series with injected corruptions.

The bar (MISSION): at least 99 % of the injected corruptions that exceed the
noise rejected, under 0.1 % of valid samples lost.  Every series is seeded;
the corruptions are placed at least a few samples apart where a rule's
documented limits (bursts, a spike next to a transition) would otherwise blur
what is measured.
"""

import numpy as np
import pytest

from boresight.errors import InputError
from boresight.telemetry.functions import dcm_rows, expected_value, quaternion_norm
from boresight.telemetry.rules import (
    MAD_TO_SIGMA,
    PRESETS,
    RULES,
    apply_preset,
    difference_filter,
    hampel,
    robust_sigma,
    smooth_filter,
    tolerance_window,
    whole_series_scales,
)

N = 100_000


@pytest.fixture
def rng():
    return np.random.default_rng(1978)


def isolated_indices(rng, n_samples, count, spacing=20):
    """Return `count` sorted sample indices at least `spacing` apart, away from the ends."""
    slots = rng.choice(n_samples // spacing - 2, size=count, replace=False) + 1
    return np.sort(slots * spacing + rng.integers(0, spacing // 2, size=count))


def recall_and_false_rate(flags, truth):
    return flags[truth].mean(), flags[~truth].mean()


# --- robust_sigma -------------------------------------------------------------------

def test_robust_sigma_of_gaussian_noise(rng):
    # The MAD estimator's standard error is 1.67 σ/√N = 0.5 % here; allow 3 of them.
    assert robust_sigma(rng.normal(5.0, 2.0, N)) == pytest.approx(2.0, rel=0.015)
    assert MAD_TO_SIGMA == pytest.approx(1.4826, abs=1e-4)


def test_robust_sigma_ignores_outliers_and_non_finite_values(rng):
    x = rng.normal(0.0, 2.0, N)
    x[: N // 10] = rng.normal(0.0, 1e6, N // 10)  # 10 % wild values: std ≈ 3e5
    x[-5:] = [np.nan, np.inf, -np.inf, np.nan, np.nan]
    # 10 % symmetric contamination widens the MAD by Φ⁻¹(0.5/0.9·…) ≈ 13 %.
    assert robust_sigma(x) == pytest.approx(2.0, rel=0.2)
    assert robust_sigma([np.nan, 1.0]) == 0.0
    assert robust_sigma([]) == 0.0
    assert robust_sigma([[1.0, 2.0], [3.0, 4.0]]) == pytest.approx(MAD_TO_SIGMA)


# --- tolerance_window ---------------------------------------------------------------

def test_tolerance_window_flags_exactly_the_injected_spikes(rng):
    y = 1.0 + rng.normal(0.0, 1e-6, N)
    spikes = rng.choice(N, size=200, replace=False)
    y[spikes] += 1e-3 * rng.choice([-1.0, 1.0], size=200)
    flags, delta = tolerance_window(y, 1.0)
    truth = np.zeros(N, dtype=bool)
    truth[spikes] = True
    assert flags[spikes].all()
    # A 5σ two-sided Gaussian tail is 5.7e-7: 0.06 false flags expected in 1e5.
    assert np.count_nonzero(flags & ~truth) <= 2
    assert delta == pytest.approx(5e-6, rel=0.05)


def test_tolerance_window_is_the_papers_open_window():
    # (3 − Δ) < y < (3 + Δ) is valid; the boundary itself is not.
    flags, delta = tolerance_window([2.5, 3.5, 2.75, 3.0, 3.25], 3.0, tolerance=0.5)
    np.testing.assert_array_equal(flags, [True, True, False, False, False])
    assert delta == 0.5


def test_a_noiseless_series_flags_no_rounding(rng):
    q = rng.normal(size=(N, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)  # norms 1 to a few ulps, mostly exactly 1
    flags, delta = tolerance_window(quaternion_norm(q), expected_value("quaternion_norm"))
    assert not flags.any()
    assert delta == pytest.approx(1e-12 + 1e-9)  # the rounding floor
    flags, _ = tolerance_window(np.full(1000, 3.0), 3.0)
    assert not flags.any()


def test_a_measured_bias_does_not_reject_valid_samples(rng):
    # A float32-normalised quaternion: norm a few float32 ulps above 1, with scatter.
    y = 1.0 + 3e-7 + rng.normal(0.0, 6e-8, N)
    y[[10, 5000]] += [2e-5, -2e-5]
    flags, delta = tolerance_window(y, 1.0)
    assert flags[[10, 5000]].all()
    # Centred on 1, the window is 6σ wide below the data and 5σ above: 0.03 false flags
    # expected (this seed has one 5.1σ sample); without the bias term, 3e-7 = 5σ would
    # put the window's edge at the data's mean and reject about half of them.
    assert np.count_nonzero(flags) <= 2 + 2
    assert delta == pytest.approx(3e-7 + 5 * 6e-8, rel=0.05)


def test_tolerance_window_on_components_flags_the_sample(rng):
    q = rng.normal(size=(1000, 4))
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    m = np.stack([  # proper rotation matrices
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)
    m += rng.normal(0.0, 1e-7, m.shape)  # telemetry quantisation
    m[123, 2, 0] += 0.01
    flags, delta = tolerance_window(dcm_rows(m), expected_value("dcm_rows"))
    assert flags.shape == (1000,)
    np.testing.assert_array_equal(np.flatnonzero(flags), [123])
    assert delta.shape == (3,)
    flags, delta = tolerance_window(dcm_rows(m), 1.0, tolerance=[1.0, 1.0, 1e-3])
    np.testing.assert_array_equal(np.flatnonzero(flags), [123])
    np.testing.assert_array_equal(delta, [1.0, 1.0, 1e-3])


def test_tolerance_window_flags_nan_without_letting_it_move_delta(rng):
    y = rng.normal(0.0, 1.0, 1000)
    _, clean_delta = tolerance_window(y, 0.0)
    y_gappy = y.copy()
    y_gappy[[3, 500]] = np.nan
    flags, delta = tolerance_window(y_gappy, 0.0)
    assert flags[[3, 500]].all()
    assert delta == pytest.approx(clean_delta, rel=0.01)
    flags, _ = tolerance_window([np.nan, np.nan], 1.0)
    assert flags.all()


def test_tolerance_window_takes_one_expected_value_per_sample(rng):
    reference = np.linspace(0.0, 10.0, 1000)
    y = reference + rng.normal(0.0, 1e-3, 1000)
    y[77] += 0.1
    flags, _ = tolerance_window(y, reference)
    np.testing.assert_array_equal(np.flatnonzero(flags), [77])


# --- hampel -------------------------------------------------------------------------

def noisy_sine_with_spikes(rng, n_spikes=500):
    t = np.arange(N)
    y = np.sin(2 * np.pi * t / 1000) + rng.normal(0.0, 1e-3, N)
    spikes = rng.choice(N, size=n_spikes, replace=False)
    y[spikes] += 0.05 * rng.choice([-1.0, 1.0], size=n_spikes)
    truth = np.zeros(N, dtype=bool)
    truth[spikes] = True
    return y, truth


@pytest.mark.parametrize("settings", [
    {"window": 7, "n_sigma": 5.0},
    dict(PRESETS["slow"].settings),
])
def test_hampel_finds_spikes_on_a_smooth_sine(rng, settings):
    # Amplitude 1, period 1000 samples: steps up to 6.3e-3, six times the noise.
    y, truth = noisy_sine_with_spikes(rng)
    recall, false_rate = recall_and_false_rate(hampel(y, **settings), truth)
    assert recall >= 0.99
    assert false_rate < 1e-3


def test_hampel_keeps_the_neighbours_of_a_spike_on_a_steep_ramp(rng):
    # A ramp of 10σ per sample: one outlier shifts its neighbours' medians by one step.
    y = 0.01 * np.arange(2000) + rng.normal(0.0, 1e-3, 2000)
    y[[500, 1300]] += [0.1, -0.1]
    np.testing.assert_array_equal(np.flatnonzero(hampel(y, window=7, n_sigma=5.0)), [500, 1300])


def test_hampel_on_a_flat_series_flags_only_the_spike():
    y = np.full(500, 27.0)  # noiseless: every MAD is 0
    y[200] = 27.5
    np.testing.assert_array_equal(np.flatnonzero(hampel(y)), [200])
    assert not hampel(np.full(500, 27.0)).any()


def test_hampel_finds_a_burst_shorter_than_half_the_window(rng):
    y = np.sin(np.arange(3000) / 200) + rng.normal(0.0, 1e-3, 3000)
    y[1000:1003] += 0.2
    np.testing.assert_array_equal(np.flatnonzero(hampel(y, window=7, n_sigma=5.0)),
                                  [1000, 1001, 1002])


def test_signal_preset_rejects_glitches_and_keeps_transitions(rng):
    levels = np.repeat(rng.integers(0, 2, size=N // 50), 50).astype(float)  # a relay
    glitches = isolated_indices(rng, N, 300, spacing=50) + 10  # ≥ 10 from a transition
    y = levels.copy()
    y[glitches] = 1.0 - y[glitches]
    np.testing.assert_array_equal(np.flatnonzero(apply_preset("signal", y)), glitches)


def test_hampel_flags_nan_and_keeps_its_neighbours(rng):
    y = np.sin(np.arange(1000) / 50) + rng.normal(0.0, 1e-3, 1000)
    y[[0, 400, 401, 999]] = np.nan
    flags = hampel(y, window=7, n_sigma=5.0)
    np.testing.assert_array_equal(np.flatnonzero(flags), [0, 400, 401, 999])
    assert hampel(np.full(20, np.nan)).all()


def test_hampel_on_components(rng):
    y = np.sin(np.arange(2000) / 100)[:, None] + rng.normal(0.0, 1e-3, (2000, 3))
    y[321, 1] += 0.05
    flags = hampel(y, window=7, n_sigma=5.0)
    assert flags.shape == (2000,)
    np.testing.assert_array_equal(np.flatnonzero(flags), [321])


# --- difference_filter --------------------------------------------------------------

def test_difference_filter_finds_spikes_on_a_fast_signal(rng):
    # Period 40 samples: steps up to 0.16, 160 times the noise; a median lags such a
    # signal, so the spike must stand out against the steps (T ≈ 0.8).
    y = np.sin(2 * np.pi * np.arange(N) / 40) + rng.normal(0.0, 1e-3, N)
    spikes = isolated_indices(rng, N, 500, spacing=10)
    y[spikes] += rng.uniform(1.5, 3.0, 500) * rng.choice([-1.0, 1.0], 500)
    truth = np.zeros(N, dtype=bool)
    truth[spikes] = True
    recall, false_rate = recall_and_false_rate(apply_preset("fast", y), truth)
    assert recall >= 0.99
    assert false_rate < 1e-3


def test_difference_filter_keeps_a_step_and_a_trend(rng):
    y = 0.3 * np.arange(1000) + rng.normal(0.0, 0.01, 1000)  # a trend of 30σ per sample
    y[600:] += 10.0  # a genuine step
    y[250] += 2.0  # a spike
    np.testing.assert_array_equal(np.flatnonzero(difference_filter(y)), [250])


def test_difference_filter_follows_the_noise_of_a_fast_parameter(rng):
    """An accelerometer whose vibration noise is ten times louder for a while (a rocket
    in a burst): the threshold follows the local size of the differences, so the loud
    stretch is not rejected (one σ for the whole series rejected 2 % of it), and spikes
    of 8·√2 local σ (8 σ of the differences) are found in both stretches."""
    n = 20_000
    t = np.arange(n)
    sigma = np.where((t > 8_000) & (t < 12_000), 0.1, 0.01)
    y = 9.8 + 0.1 * np.sin(2 * np.pi * t / 5000) + rng.normal(0.0, 1.0, n) * sigma
    rows = np.sort(rng.choice(np.arange(100, n - 100, 50), 120, replace=False))
    y[rows] += rng.choice([-1.0, 1.0], len(rows)) * 8.0 * sigma[rows] * np.sqrt(2.0)
    flags = difference_filter(y)
    assert flags[rows].mean() >= 0.95
    clean = np.ones(n, dtype=bool)
    clean[rows] = False
    assert flags[clean].mean() < 1e-4


def test_difference_filter_ends_nan_and_short_series(rng):
    y = rng.normal(0.0, 1e-3, 500)
    y[0] += 1.0  # an end sample: only one difference to judge it
    y[300] = np.nan
    np.testing.assert_array_equal(np.flatnonzero(difference_filter(y)), [0, 300])
    np.testing.assert_array_equal(difference_filter([1.0, 5.0]), [False, False])
    np.testing.assert_array_equal(difference_filter([np.nan, 5.0]), [True, False])


# --- smooth_filter ------------------------------------------------------------------

def _orbit_like(rng, n=50_000, sigma=1e-5):
    """A smooth function that moves ~100 noise σ a sample (an orbit's (1) at 1 Hz)."""
    t = np.arange(n, dtype=np.float64)
    clean = 0.9 * np.sin(2 * np.pi * t / 5700) + 0.3 * np.cos(2 * np.pi * t / 1900)
    return clean + rng.normal(0.0, sigma, n)


def test_smooth_filter_finds_spikes_under_the_step_that_hides_them_from_medians(rng):
    """Spikes of 30 noise σ on a function moving 100 σ a sample: the cubic residual
    finds ≥ 99 % of them with < 0.1 % of the valid samples lost; Hampel's threshold
    holds a step and the difference filter's σ is that of the steps, so neither
    finds a fifth of them (where the function turns, its steps are smaller)."""
    y = _orbit_like(rng)
    assert np.median(np.abs(np.diff(y))) > 50 * 1e-5
    spikes = isolated_indices(rng, len(y), 500, spacing=10)
    y[spikes] += 30 * 1e-5 * rng.choice([-1.0, 1.0], 500)
    truth = np.zeros(len(y), dtype=bool)
    truth[spikes] = True
    recall, false_rate = recall_and_false_rate(smooth_filter(y), truth)
    assert recall >= 0.99
    assert false_rate < 1e-3
    assert recall_and_false_rate(apply_preset("slow", y), truth)[0] < 0.2
    assert recall_and_false_rate(difference_filter(y), truth)[0] < 0.2


def test_smooth_filter_finds_faults_side_by_side_and_keeps_their_neighbours(rng):
    """Two equal spikes side by side throw their outer neighbours' cubics off by half
    of themselves, more than their own third: both are found, the neighbours kept;
    a huge spike costs no neighbour."""
    y = _orbit_like(rng, 5_000)
    y[[1000, 1001]] += 1e-3  # 100 σ each, the same sign
    y[[2000, 2001]] += [1e-3, -1e-3]
    y[[3000, 3002]] += [5e-4, 8e-4]
    y[4000] += 1e3
    np.testing.assert_array_equal(np.flatnonzero(smooth_filter(y)),
                                  [1000, 1001, 2000, 2001, 3000, 3002, 4000])


def test_smooth_filter_on_a_step_nan_ends_and_components(rng):
    y = _orbit_like(rng, 5_000)
    y[2500:] += 0.5  # a genuine step costs the samples about it, at most four
    stepped = np.flatnonzero(smooth_filter(y))
    assert 1 <= len(stepped) <= 4 and np.all(np.abs(stepped - 2499.5) < 2.5)
    y = _orbit_like(rng, 5_000)
    y[[0, 4999]] += 1e-3  # the ends, judged by an extrapolated quadratic
    y[1500] = np.nan
    np.testing.assert_array_equal(np.flatnonzero(smooth_filter(y)), [0, 1500, 4999])
    both = np.column_stack([_orbit_like(rng, 5_000), _orbit_like(rng, 5_000)])
    both[700, 0] += 1e-3
    both[900, 1] -= 1e-3
    np.testing.assert_array_equal(np.flatnonzero(smooth_filter(both)), [700, 900])


def test_smooth_filter_on_the_samples_own_times(rng):
    """A series with 3 % of its samples dropped and its clock jittered by 10 %: on the
    sample index the cubic across each gap is off by tens of σ and valid samples are
    rejected; on the samples' times none is, and the spikes are still found."""
    t = np.cumsum(rng.uniform(0.9, 1.1, 20_000))
    t = np.delete(t, rng.choice(np.arange(10, 19_990), 600, replace=False))
    y = 0.9 * np.sin(2 * np.pi * t / 5700) + rng.normal(0.0, 1e-5, len(t))
    spikes = isolated_indices(rng, len(t), 200, spacing=20)
    y[spikes] += 30e-5 * rng.choice([-1.0, 1.0], 200)
    truth = np.zeros(len(t), dtype=bool)
    truth[spikes] = True
    on_index = recall_and_false_rate(smooth_filter(y), truth)
    on_times = recall_and_false_rate(smooth_filter(y, times=t), truth)
    assert on_index[1] > 1e-2
    assert on_times[0] >= 0.99 and on_times[1] < 1e-3
    scales = whole_series_scales("smooth_filter", y, times=t)
    np.testing.assert_array_equal(smooth_filter(y, times=t, **scales), smooth_filter(y, times=t))
    with pytest.raises(InputError, match="strictly increasing"):
        smooth_filter(y, times=t[::-1])
    with pytest.raises(InputError, match="one value per sample"):
        smooth_filter(y, times=t[:10])


def test_smooth_filter_with_the_whole_series_scales_of_another(rng):
    first, second = _orbit_like(rng, 20_000), _orbit_like(rng, 20_000)
    second[[5000, 12000]] += 1e-3
    scales = whole_series_scales("smooth_filter", first)
    assert scales["sigma_floor"][0] == pytest.approx(0.75e-5, rel=0.05)
    np.testing.assert_array_equal(np.flatnonzero(smooth_filter(second, **scales)),
                                  [5000, 12000])


# --- presets, errors, inputs --------------------------------------------------------

def test_presets_cover_the_papers_kinds_and_raise_nothing_on_clean_data(rng):
    assert set(PRESETS) == {"slow", "fast", "signal"}
    t = np.arange(N)
    noise = rng.normal(0.0, 1e-4, N)
    clean = {  # each preset on the kind of parameter it is meant for
        "slow": 20.0 + 0.1 * np.sin(2 * np.pi * t / 5000) + noise,  # a temperature
        "fast": np.sin(2 * np.pi * t / 25) + noise,  # a vibration
        "signal": 27.0 * np.repeat(rng.integers(0, 2, N // 40), 40) + noise,  # a relay, V
    }
    for name, preset in PRESETS.items():
        flags = apply_preset(name, clean[name])
        np.testing.assert_array_equal(flags, RULES[preset.method](clean[name], **preset.settings))
        assert np.count_nonzero(flags) <= 2, name  # 5σ tails: ~0.1 expected
    with pytest.raises(TypeError):
        PRESETS["slow"].settings["window"] = 3  # read-only


@pytest.mark.parametrize(("call", "message"), [
    (lambda: tolerance_window(np.zeros(5), None), "expected is None"),
    (lambda: tolerance_window(np.zeros((5, 2, 2)), 0.0), r"y must have shape \(N,\) or \(N, k\)"),
    (lambda: tolerance_window(np.zeros(5), np.zeros(4)), "expected must broadcast"),
    (lambda: tolerance_window(np.zeros((5, 3)), np.zeros(5)), "expected must broadcast"),
    (lambda: tolerance_window(np.zeros(5), 0.0, tolerance=-1.0), "tolerance must be ≥ 0"),
    (lambda: tolerance_window(np.zeros((5, 3)), 0.0, tolerance=[1, 2]), "tolerance must be"),
    (lambda: tolerance_window(np.zeros(5), 0.0, n_sigma=0.0), "n_sigma"),
    (lambda: hampel(np.zeros(50), window=6), "window must be an odd integer"),
    (lambda: hampel(np.zeros(50), window=1), "window must be an odd integer"),
    (lambda: hampel(np.zeros(50), window="7"), "window must be an odd integer"),
    (lambda: hampel(np.zeros(50), n_sigma=-3), "n_sigma"),
    (lambda: difference_filter(np.zeros((5, 2, 2))), "y must have shape"),
    (lambda: difference_filter(np.zeros(50), n_sigma=np.nan), "n_sigma"),
    (lambda: smooth_filter(np.zeros(50), window=4), "window must be an odd integer"),
    (lambda: smooth_filter(np.zeros(50), n_sigma=0), "n_sigma"),
    (lambda: apply_preset("medium", np.zeros(50)), "not a preset; use one of slow, fast"),
])
def test_wrong_arguments_raise_input_error(call, message):
    with pytest.raises(InputError, match=message):
        call()


@pytest.mark.parametrize("rule", [
    lambda y: tolerance_window(y, 0.0),
    hampel,
    difference_filter,
    smooth_filter,
])
def test_rules_do_not_modify_their_input(rng, rule):
    y = rng.normal(size=(1000, 2))
    y[5, 1] = np.nan
    copy = y.copy()
    rule(y)
    np.testing.assert_array_equal(y, copy)


@pytest.mark.parametrize("rule", [
    lambda y: tolerance_window(y, 0.0)[0],
    hampel,
    difference_filter,
    smooth_filter,
])
def test_rules_on_empty_and_all_bad_series(rule):
    assert rule(np.zeros(0)).shape == (0,)
    assert rule(np.array([np.inf, -np.inf, np.nan, 1e308, -1e308])).shape == (5,)
