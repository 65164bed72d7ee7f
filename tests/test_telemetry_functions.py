"""Characteristic functions of paper 001 on synthetic telemetry with exact truth.

Each invariant is checked on valid data (random unit quaternions, the proper
rotation matrices built from them, orbits in a point-mass and a J2 field) to a
tolerance a few float64 roundings wide, then on corrupted data, where it must
change by the amount the algebra predicts.
"""

import numpy as np
import pytest

from boresight.errors import InputError
from boresight.telemetry.functions import (
    FUNCTIONS,
    dcm_columns,
    dcm_rows,
    dcm_total,
    expected_value,
    gravity_meridian,
    gravity_meridian_normalised,
    quaternion_norm,
    sin_cos,
    sum_of_squares,
    thrust_axis,
    unit_vector_sum,
)

MU_EARTH = 3.986004418e14  # m³/s², WGS 84 / EGM96 gravitational parameter
J2 = 1.08263e-3  # EGM96 unnormalised second zonal harmonic
EARTH_RADIUS = 6378137.0  # m, WGS 84 equatorial radius
N = 20_000


@pytest.fixture
def rng():
    return np.random.default_rng(20240601)


def unit_quaternions(rng, n=N):
    q = rng.normal(size=(n, 4))  # isotropic in R⁴: uniform on the unit 3-sphere
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def rotation_matrices(q):
    """Return the proper rotation matrices of scalar-first unit quaternions (w, x, y, z)."""
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)


def orbit_positions(rng, n=N):
    """Return positions (m) in random directions from LEO to GEO radius."""
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return direction * rng.uniform(6.6e6, 4.2e7, size=(n, 1))


def point_mass_gravity(r):
    return -MU_EARTH * r / np.linalg.norm(r, axis=1, keepdims=True) ** 3


def j2_gravity(r):
    """Return the point-mass plus J2 acceleration (m/s²) at positions r (m), z the pole."""
    x, y, z = r.T
    radius = np.linalg.norm(r, axis=1)
    k = 1.5 * J2 * (EARTH_RADIUS / radius) ** 2
    s = 5 * z**2 / radius**2
    factor = -MU_EARTH / radius**3
    return np.stack([factor * x * (1 - k * (s - 1)),
                     factor * y * (1 - k * (s - 1)),
                     factor * z * (1 - k * (s - 3))], axis=-1)


# --- sums of squares, unit vectors (1) ---------------------------------------------

def test_sum_of_squares_by_hand():
    np.testing.assert_array_equal(sum_of_squares([[1.0, 2.0, 2.0], [3.0, 4.0, 12.0]]),
                                  [9.0, 169.0])
    np.testing.assert_array_equal(sum_of_squares([[-2.0], [0.5]]), [4.0, 0.25])
    # The paper plots the magnitude, the square root: a 3-4-12 vector has length 13.
    assert np.sqrt(sum_of_squares([[3.0, 4.0, 12.0]]))[0] == 13.0


def test_unit_vector_sum_by_hand():
    r = [[3.0, 4.0, 0.0]]  # (3 + 4) / 5
    v = [[2.0, 2.0, 2.0]]  # 6 / (2√3) = √3
    w = [[0.0, 0.0, -7.0]]  # -1
    y = unit_vector_sum(np.stack([r, v, w], axis=1))
    assert y.shape == (1,)
    assert abs(y[0] - (1.4 + np.sqrt(3.0) - 1.0)) < 1e-15


def test_unit_vector_sum_ignores_the_lengths(rng):
    # Formula (1) normalises each vector, so metres and m/s may be mixed.
    vectors = rng.normal(size=(N, 2, 3))
    scaled = vectors * np.array([7.0e6, 7.5e3])[None, :, None]
    np.testing.assert_allclose(unit_vector_sum(scaled), unit_vector_sum(vectors),
                               rtol=0, atol=1e-14)
    assert np.all(np.abs(unit_vector_sum(vectors)) <= 2 * np.sqrt(3) + 1e-15)


def test_unit_vector_sum_of_a_zero_vector_is_nan():
    vectors = np.array([[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    np.testing.assert_array_equal(unit_vector_sum(vectors), [np.nan, 2.0])


# --- quaternion and sin/cos norms ---------------------------------------------------

def test_quaternion_norm_of_unit_quaternions_is_one(rng):
    q = unit_quaternions(rng)
    assert np.abs(quaternion_norm(q) - expected_value("quaternion_norm")).max() <= 1e-15


def test_quaternion_norm_does_not_depend_on_the_component_order(rng):
    q = rng.normal(size=(100, 4))
    scalar_last = np.roll(q, -1, axis=1)
    np.testing.assert_allclose(quaternion_norm(scalar_last), quaternion_norm(q), rtol=1e-15)
    np.testing.assert_array_equal(quaternion_norm(-q), quaternion_norm(q))  # q and -q: one attitude


def test_quaternion_norm_changes_by_2qe_plus_e2_for_a_corrupted_component(rng):
    q = unit_quaternions(rng, 1000)
    error = 0.01
    corrupted = q.copy()
    corrupted[:, 2] += error
    # Within a few roundings of a sum near 1 (2.2e-16 each).
    np.testing.assert_allclose(quaternion_norm(corrupted) - 1.0, 2 * q[:, 2] * error + error**2,
                               rtol=0, atol=1e-15)


def test_sin_cos_pairs_have_unit_norm(rng):
    alpha = rng.uniform(-np.pi, np.pi, N)
    y = sin_cos(np.column_stack([np.sin(alpha), np.cos(alpha)]))
    assert np.abs(y - expected_value("sin_cos")).max() <= 1e-15
    corrupted = sin_cos([[np.sin(0.3), np.cos(0.3) + 0.1]])
    assert abs(corrupted[0] - 1.0 - (2 * 0.1 * np.cos(0.3) + 0.01)) < 1e-15


# --- direction-cosine matrices (2) --------------------------------------------------

def test_rotation_matrices_have_unit_rows_and_columns_and_total_three(rng):
    m = rotation_matrices(unit_quaternions(rng))
    # The matrices are proper rotations, or the test proves nothing.
    np.testing.assert_allclose(m @ m.transpose(0, 2, 1), np.broadcast_to(np.eye(3), m.shape),
                               atol=3e-15)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-14)
    assert dcm_rows(m).shape == dcm_columns(m).shape == (N, 3)
    assert np.abs(dcm_rows(m) - expected_value("dcm_rows")).max() <= 1e-14
    assert np.abs(dcm_columns(m) - expected_value("dcm_columns")).max() <= 1e-14
    assert np.abs(dcm_total(m) - expected_value("dcm_total")).max() <= 1e-14


def test_dcm_sums_change_by_2me_plus_e2_for_a_corrupted_element(rng):
    m = rotation_matrices(unit_quaternions(rng, 1000))
    i, j, error = 1, 2, 0.02
    corrupted = m.copy()
    corrupted[:, i, j] += error
    change = 2 * m[:, i, j] * error + error**2
    np.testing.assert_allclose(dcm_total(corrupted) - dcm_total(m), change, atol=1e-15)
    rows = dcm_rows(corrupted) - dcm_rows(m)
    columns = dcm_columns(corrupted) - dcm_columns(m)
    # Only row i and column j move: together they point at the element.
    np.testing.assert_allclose(rows[:, i], change, atol=1e-15)
    np.testing.assert_allclose(columns[:, j], change, atol=1e-15)
    assert np.all(np.delete(rows, i, axis=1) == 0)
    assert np.all(np.delete(columns, j, axis=1) == 0)


def test_dcm_sums_cannot_see_a_sign_flip(rng):
    # A documented blind spot of every sum of squares: m_ij → -m_ij.
    m = rotation_matrices(unit_quaternions(rng, 100))
    flipped = m.copy()
    flipped[:, 0, 1] *= -1
    np.testing.assert_array_equal(dcm_total(flipped), dcm_total(m))


# --- the meridian plane (3) ----------------------------------------------------------

@pytest.mark.parametrize("gravity", [point_mass_gravity, j2_gravity])
def test_gravity_meridian_is_zero_for_an_axially_symmetric_field(rng, gravity):
    r = orbit_positions(rng)
    g = gravity(r)
    scale = np.linalg.norm(r, axis=1) * np.linalg.norm(g, axis=1)  # about 6e7 m²/s² in LEO
    assert np.abs(gravity_meridian(r, g) / scale).max() < 1e-9
    assert np.abs(gravity_meridian_normalised(r, g)).max() < 1e-9


def test_the_j2_field_is_not_radial(rng):
    # Without this the J2 case above would repeat the point-mass case.
    r = orbit_positions(rng)
    g = j2_gravity(r)
    sine = np.linalg.norm(np.cross(r, g), axis=1) / (np.linalg.norm(r, axis=1)
                                                      * np.linalg.norm(g, axis=1))
    assert sine.max() > 1e-3


def test_gravity_meridian_of_corrupted_projections(rng):
    r = orbit_positions(rng, 1000)
    g = j2_gravity(r)
    delta_r, delta_g = 1.0e4, 0.05  # 10 km and 0.05 m/s²
    r_bad = r.copy()
    r_bad[:, 0] += delta_r
    g_bad = g.copy()
    g_bad[:, 1] += delta_g
    # e_z = (r_x + δ)·g_y − r_y·g_x = δ·g_y, since the uncorrupted e_z is 0.
    np.testing.assert_allclose(gravity_meridian(r_bad, g), delta_r * g[:, 1], rtol=1e-6,
                               atol=1e-6)
    np.testing.assert_allclose(gravity_meridian(r, g_bad), r[:, 0] * delta_g, rtol=1e-6,
                               atol=1e-6)
    # r_z does not enter (3) without a transform: a documented blind spot.
    r_z_bad = r.copy()
    r_z_bad[:, 2] += delta_r
    assert np.abs(gravity_meridian_normalised(r_z_bad, g)).max() < 1e-9


def test_gravity_meridian_through_the_measurement_frame_transform(rng):
    r = orbit_positions(rng)
    g = j2_gravity(r)
    # One rotation from the geocentric inertial frame to a measurement frame...
    measurement_from_geocentric = rotation_matrices(unit_quaternions(rng, 1))[0]
    r_measured = r @ measurement_from_geocentric.T
    g_measured = g @ measurement_from_geocentric.T
    # In the wrong frame only the J2 part, ~1e-3 of g, is out of the meridian plane (a
    # point-mass g is parallel to r in every frame, so (3) cannot check the frame).
    wrong_frame = np.abs(gravity_meridian_normalised(r_measured, g_measured))
    assert wrong_frame.max() > 1e-4 and np.median(wrong_frame) > 1e-6
    transform = measurement_from_geocentric.T
    assert np.abs(gravity_meridian_normalised(r_measured, g_measured, transform)).max() < 1e-9
    scale = np.linalg.norm(r, axis=1) * np.linalg.norm(g, axis=1)
    assert np.abs(gravity_meridian(r_measured, g_measured, transform) / scale).max() < 1e-9
    # ...and one per sample, (N, 3, 3).
    per_sample = rotation_matrices(unit_quaternions(rng))
    r_each = np.einsum("nij,nj->ni", per_sample, r)
    g_each = np.einsum("nij,nj->ni", per_sample, g)
    back = per_sample.transpose(0, 2, 1)
    assert np.abs(gravity_meridian_normalised(r_each, g_each, back)).max() < 1e-9
    # With the transform every one of the six projections counts: corrupt a z one.
    r_each[:, 2] += 1.0e4
    assert np.median(np.abs(gravity_meridian_normalised(r_each, g_each, back))) > 1e-5


def test_gravity_meridian_normalised_is_a_sine():
    r = [[1.0, 0.0, 0.0]]
    g = [[np.cos(2.0), np.sin(2.0), 0.0]]  # 2 rad from r, in the equatorial plane
    assert abs(gravity_meridian_normalised(r, g)[0] - np.sin(2.0)) < 1e-15
    np.testing.assert_array_equal(gravity_meridian_normalised([[0.0, 0.0, 0.0]], g), [np.nan])


# --- the apparent acceleration (4) ---------------------------------------------------

def test_thrust_axis_is_zero_along_the_body_axis(rng):
    m = rotation_matrices(unit_quaternions(rng))
    m1 = m[:, 0, :]  # the longitudinal axis in the measurement frame
    a = m1 * rng.uniform(1.0, 50.0, size=(N, 1))  # m/s²
    y = thrust_axis(a, m1)
    assert y.shape == (N, 3)
    assert np.abs(y - expected_value("thrust_axis")).max() < 1e-15
    # m1 is normalised too: a slightly off-unit telemetered row gives the same answer.
    assert np.abs(thrust_axis(a, 1.001 * m1)).max() < 1e-15


def test_thrust_axis_of_a_misaligned_thrust_is_the_chord(rng):
    m = rotation_matrices(unit_quaternions(rng, 1000))
    m1, m2 = m[:, 0, :], m[:, 1, :]  # two orthonormal rows
    angle = 0.01  # rad between thrust and axis
    a = 20.0 * (np.cos(angle) * m1 + np.sin(angle) * m2)
    chord = np.linalg.norm(thrust_axis(a, m1), axis=1)
    np.testing.assert_allclose(chord, 2 * np.sin(angle / 2), rtol=1e-12)


def test_thrust_axis_uses_the_euclidean_norm_not_the_printed_one():
    # Paper slip before (4): sqrt(Σ a_i) for negative components would be NaN.
    y = thrust_axis([[-3.0, -4.0, 0.0]], [[-0.6, -0.8, 0.0]])
    np.testing.assert_allclose(y, 0.0, atol=1e-16)
    np.testing.assert_array_equal(thrust_axis([[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]]),
                                  [[np.nan] * 3])


# --- the registry, NaN, shapes, inputs ----------------------------------------------

def valid_arguments(rng, n=50):
    """Return valid arguments for every function in FUNCTIONS."""
    q = unit_quaternions(rng, n)
    m = rotation_matrices(q)
    r = orbit_positions(rng, n)
    alpha = rng.uniform(0, 2 * np.pi, n)
    return {
        "sum_of_squares": (rng.normal(size=(n, 3)),),
        "unit_vector_sum": (rng.normal(size=(n, 2, 3)),),
        "quaternion_norm": (q,),
        "sin_cos": (np.column_stack([np.sin(alpha), np.cos(alpha)]),),
        "dcm_rows": (m,),
        "dcm_columns": (m,),
        "dcm_total": (m,),
        "dcm_cofactor": (m,),
        "gravity_meridian": (r, j2_gravity(r)),
        "gravity_meridian_normalised": (r, j2_gravity(r)),
        "thrust_axis": (9.8 * m[:, 0, :], m[:, 0, :]),
        "quaternion_continuity": (smooth_quaternions(n),),
    }


def smooth_quaternions(n):
    """A slow rotation about a turning axis, sampled evenly: continuity holds to ~1e-10."""
    t = 1e-3 * np.arange(n) / n
    half = 0.5 * (0.2 + 0.3 * t)
    axis = np.column_stack([np.cos(t), np.sin(t), 0.5 + 0 * t])
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return np.column_stack([np.cos(half), np.sin(half)[:, None] * axis])


def test_the_registry_and_the_expected_values(rng):
    assert set(FUNCTIONS) == {"sum_of_squares", "unit_vector_sum", "quaternion_norm", "sin_cos",
                              "dcm_rows", "dcm_columns", "dcm_total", "dcm_cofactor",
                              "gravity_meridian", "gravity_meridian_normalised", "thrust_axis",
                              "quaternion_continuity"}
    assert expected_value("sum_of_squares") is None
    assert expected_value("unit_vector_sum") is None
    for name, arguments in valid_arguments(rng).items():
        expected = expected_value(name)
        if expected is not None:
            residual = np.abs(FUNCTIONS[name](*arguments) - expected)
            if name == "gravity_meridian":  # m²/s²: relative to |r||g|
                r, g = arguments
                residual /= np.linalg.norm(r, axis=1) * np.linalg.norm(g, axis=1)
            assert residual.max() < 1e-9, name
    with pytest.raises(InputError, match="quaternion_norm"):
        expected_value("quaternion")


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_nan_in_gives_nan_out_for_that_sample_only(rng, name):
    arguments = [a.copy() for a in valid_arguments(rng)[name]]
    arguments[0][7] = np.nan  # one element of sample 7 would do; a whole sample too
    arguments[-1][11] = np.inf
    y = FUNCTIONS[name](*arguments)  # warnings are errors: this must also be silent
    y = y.reshape(len(y), -1)
    assert np.all(np.isnan(y[7]))
    assert not np.all(np.isfinite(y[11]))
    # (The continuity of a bad sample's neighbours is taken from their other side.)
    assert np.all(np.isfinite(np.delete(y, [7, 11], axis=0)))


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_inputs_are_not_modified(rng, name):
    arguments = valid_arguments(rng)[name]
    copies = [a.copy() for a in arguments]
    FUNCTIONS[name](*arguments)
    for argument, copy in zip(arguments, copies, strict=True):
        np.testing.assert_array_equal(argument, copy)


@pytest.mark.parametrize(("call", "message"), [
    (lambda: quaternion_norm(np.zeros((5, 3))), r"q must have shape \(N, 4\).*\(5, 3\)"),
    (lambda: quaternion_norm(np.zeros(4)), r"q must have shape \(N, 4\)"),
    (lambda: sin_cos(np.zeros((5, 3))), r"p must have shape \(N, 2\)"),
    (lambda: sum_of_squares(np.zeros(5)), r"components must have shape \(N, k\)"),
    (lambda: unit_vector_sum(np.zeros((5, 3))), r"vectors must have shape \(N, k, 3\)"),
    (lambda: dcm_total(np.zeros((5, 9))), r"m must have shape \(N, 3, 3\).*reshape"),
    (lambda: dcm_rows(np.zeros((5, 3, 2))), r"m must have shape"),
    (lambda: gravity_meridian(np.zeros((5, 2)), np.zeros((5, 3))), r"^r must have shape"),
    (lambda: gravity_meridian(np.zeros((5, 3)), np.zeros((4, 3))), r"r has 5, g has 4"),
    (lambda: gravity_meridian(np.ones((5, 3)), np.ones((5, 3)), np.eye(2)), r"transform"),
    (lambda: gravity_meridian(np.ones((5, 3)), np.ones((5, 3)), np.ones((4, 3, 3))),
     r"transform"),
    (lambda: gravity_meridian(np.ones((5, 3)), np.ones((5, 3)), np.full((3, 3), np.nan)),
     r"transform .* must be finite"),
    (lambda: thrust_axis(np.ones((5, 3)), np.ones((5, 4))), r"m1 must have shape \(N, 3\)"),
    (lambda: quaternion_norm([["a", "b", "c", "d"]]), r"q must be an array of numbers"),
])
def test_wrong_arguments_raise_input_error_naming_the_argument(call, message):
    with pytest.raises(InputError, match=message):
        call()


def test_input_error_is_a_value_error():
    with pytest.raises(ValueError):
        dcm_total(np.zeros((2, 2)))
