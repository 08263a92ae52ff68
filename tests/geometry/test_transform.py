"""Tests for robosight.geometry.transform: SE(3) ``Transform`` and the Z-Y-X roll/pitch/yaw convention.

Round trips are hypothesis properties (derandomized, so every run draws the same examples); analytic cases
are parametrized tables whose expected values are written out by hand.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosight.errors import InputError
from robosight.geometry import Transform, matrix_to_rpy, rpy_to_matrix

GEOMETRY_PROPERTY = settings(deadline=None, max_examples=60, derandomize=True, database=None)

ATOL = 1e-9
DEG = math.pi / 180.0


# ----- elementary rotations, written out here so the tests do not trust SciPy's conventions ----------
def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula, independent of SciPy."""
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def rotvec_matrix(rvec: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(rvec))
    return np.eye(3) if angle == 0.0 else axis_angle_matrix(rvec, angle)


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Map angles to (-pi, pi] so that -pi and pi compare equal."""
    return np.angle(np.exp(1j * np.asarray(a)))


# ----- strategies ----------------------------------------------------------------------------------
finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
points_n3 = st.integers(min_value=0, max_value=8).flatmap(
    lambda n: st.lists(st.tuples(finite, finite, finite), min_size=n, max_size=n)
).map(lambda rows: np.array(rows, dtype=np.float64).reshape(-1, 3))

unit_component = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)
quaternions = (
    st.tuples(unit_component, unit_component, unit_component, unit_component)
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
)
rvecs = st.tuples(
    *[st.floats(min_value=-2.0 * math.pi, max_value=2.0 * math.pi, allow_nan=False)] * 3
).map(np.array)
roll_yaw = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
pitch_away_from_gimbal_lock = st.floats(min_value=-89.0 * DEG, max_value=89.0 * DEG, allow_nan=False)


@st.composite
def transforms(draw: st.DrawFn) -> Transform:
    return Transform.from_quaternion(draw(quaternions), draw(vec3))


# ----- rvec / tvec ---------------------------------------------------------------------------------
@GEOMETRY_PROPERTY
@given(rvec=rvecs, tvec=vec3)
def test_rvec_tvec_round_trip_gives_the_same_rotation_and_translation(rvec, tvec):
    t = Transform.from_rvec_tvec(rvec, tvec)
    rvec_out, tvec_out = t.as_rvec_tvec()
    expected_rotation = rotvec_matrix(rvec)
    assert np.allclose(t.rotation, expected_rotation, atol=ATOL)
    # The rotation vector is only defined up to sign/2*pi; the rotation it stands for is not.
    assert np.allclose(rotvec_matrix(rvec_out), expected_rotation, atol=ATOL)
    assert np.linalg.norm(rvec_out) <= math.pi + 1e-12
    assert np.allclose(tvec_out, tvec, atol=0)


@GEOMETRY_PROPERTY
@given(rvec=rvecs.filter(lambda r: np.linalg.norm(r) < math.pi - 1e-3), tvec=vec3)
def test_rvec_with_angle_below_pi_comes_back_unchanged(rvec, tvec):
    rvec_out, _ = Transform.from_rvec_tvec(rvec, tvec).as_rvec_tvec()
    assert np.allclose(rvec_out, rvec, atol=1e-9)


def test_rvec_tvec_accepts_opencv_column_vectors():
    rvec = np.array([[0.1], [-0.2], [0.3]])
    tvec = np.array([[1.0], [2.0], [3.0]])
    t = Transform.from_rvec_tvec(rvec, tvec)
    rvec_out, tvec_out = t.as_rvec_tvec()
    assert rvec_out.shape == (3,) and tvec_out.shape == (3,)
    assert np.allclose(rvec_out, rvec.ravel())
    assert np.array_equal(tvec_out, tvec.ravel())


def test_rvec_tvec_agrees_with_opencv_rodrigues():
    cv2 = pytest.importorskip("cv2")
    rvec = np.array([0.4, -1.1, 2.0])
    rotation_cv, _ = cv2.Rodrigues(rvec)
    assert np.allclose(Transform.from_rvec_tvec(rvec, [0, 0, 0]).rotation, rotation_cv, atol=1e-12)


# ----- matrix --------------------------------------------------------------------------------------
@GEOMETRY_PROPERTY
@given(t=transforms())
def test_matrix_round_trip_reproduces_the_transform(t):
    again = Transform(t.matrix)
    assert again == t
    from_parts = Transform.from_rt(t.rotation, t.translation)
    assert np.allclose(from_parts.matrix, t.matrix, atol=0)
    assert np.array_equal(t.matrix[3], [0.0, 0.0, 0.0, 1.0])


# ----- quaternion ----------------------------------------------------------------------------------
@GEOMETRY_PROPERTY
@given(q=quaternions, tvec=vec3)
def test_quaternion_round_trip_returns_the_normalised_quaternion_with_w_nonnegative(q, tvec):
    t = Transform.from_quaternion(q, tvec)
    q_out = t.as_quaternion()
    q_unit = q / np.linalg.norm(q)
    assert q_out.shape == (4,)
    assert q_out[3] >= 0.0
    assert math.isclose(np.linalg.norm(q_out), 1.0, abs_tol=1e-12)
    # q and -q are the same rotation; the returned one is whichever of the two has w >= 0.
    sign = 1.0 if np.dot(q_out, q_unit) >= 0 else -1.0
    assert np.allclose(q_out, sign * q_unit, atol=1e-9)
    assert np.allclose(Transform.from_quaternion(q_out, tvec).matrix, t.matrix, atol=1e-12)


@GEOMETRY_PROPERTY
@given(q=quaternions, tvec=vec3, scale=st.floats(min_value=0.01, max_value=100.0))
def test_quaternion_sign_and_scale_do_not_change_the_rotation(q, tvec, scale):
    t = Transform.from_quaternion(q, tvec)
    assert np.allclose(Transform.from_quaternion(-q, tvec).matrix, t.matrix, atol=1e-12)
    assert np.allclose(Transform.from_quaternion(scale * q, tvec).matrix, t.matrix, atol=1e-12)


@pytest.mark.parametrize(
    ("quaternion_xyzw", "point", "expected"),
    [
        # 90 deg about z, scalar last: x -> y. Read as (w, x, y, z) it would be 180 deg about (0, 1, 1).
        ((0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
        ((math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
        ((0.0, 1.0, 0.0, 0.0), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)),  # 180 deg about y
        ((0.0, 0.0, 0.0, 1.0), (1.0, 2.0, 3.0), (1.0, 2.0, 3.0)),  # identity
    ],
    ids=["z90_x_to_y", "x90_y_to_z", "y180_x_to_minus_x", "identity"],
)
def test_quaternion_is_read_as_x_y_z_w(quaternion_xyzw, point, expected):
    t = Transform.from_quaternion(quaternion_xyzw, [0, 0, 0])
    assert np.allclose(t.apply(point), expected, atol=1e-12)


def test_as_quaternion_of_identity_is_0_0_0_1():
    assert np.array_equal(Transform.identity().as_quaternion(), [0.0, 0.0, 0.0, 1.0])


# ----- roll / pitch / yaw (intrinsic Z-Y-X) ------------------------------------------------------------
@GEOMETRY_PROPERTY
@given(roll=roll_yaw, pitch=pitch_away_from_gimbal_lock, yaw=roll_yaw)
def test_rpy_to_matrix_is_rz_yaw_times_ry_pitch_times_rx_roll(roll, pitch, yaw):
    assert np.allclose(rpy_to_matrix(roll, pitch, yaw), rz(yaw) @ ry(pitch) @ rx(roll), atol=1e-12)


@GEOMETRY_PROPERTY
@given(roll=roll_yaw, pitch=pitch_away_from_gimbal_lock, yaw=roll_yaw)
def test_rpy_round_trip_through_matrix_returns_the_same_angles(roll, pitch, yaw):
    rpy = matrix_to_rpy(rpy_to_matrix(roll, pitch, yaw))
    assert rpy.shape == (3,)
    assert np.allclose(wrap_angle(rpy - [roll, pitch, yaw]), 0.0, atol=1e-7)
    assert -math.pi / 2 <= rpy[1] <= math.pi / 2


@GEOMETRY_PROPERTY
@given(roll=roll_yaw, pitch=pitch_away_from_gimbal_lock, yaw=roll_yaw, tvec=vec3)
def test_transform_from_rpy_and_as_rpy_round_trip(roll, pitch, yaw, tvec):
    t = Transform.from_rpy(roll, pitch, yaw, tvec)
    assert np.allclose(wrap_angle(t.as_rpy() - [roll, pitch, yaw]), 0.0, atol=1e-7)
    assert np.allclose(t.rotation, rz(yaw) @ ry(pitch) @ rx(roll), atol=1e-12)
    assert np.array_equal(t.translation, tvec)


@pytest.mark.parametrize(
    ("rpy_deg", "point", "expected"),
    [
        ((0, 0, 90), (1, 0, 0), (0, 1, 0)),  # yaw 90: x-axis -> y-axis
        ((0, 0, 90), (0, 1, 0), (-1, 0, 0)),
        ((0, 0, 90), (0, 0, 1), (0, 0, 1)),
        ((0, 90, 0), (1, 0, 0), (0, 0, -1)),  # pitch 90 about y: x -> -z
        ((0, 90, 0), (0, 0, 1), (1, 0, 0)),
        ((90, 0, 0), (0, 1, 0), (0, 0, 1)),  # roll 90 about x: y -> z
        ((90, 0, 0), (0, 0, 1), (0, -1, 0)),
        # Combined angles tell intrinsic Z-Y-X from the other orders: Rz(90) Rx(90) sends x -> y,
        # whereas Rx(90) Rz(90) would send x -> z.
        ((90, 0, 90), (1, 0, 0), (0, 1, 0)),
        ((90, 0, 90), (0, 1, 0), (0, 0, 1)),
        ((90, 0, 90), (0, 0, 1), (1, 0, 0)),
        # Rz(90) Ry(90) sends x -> -z, whereas Ry(90) Rz(90) would send x -> y.
        ((0, 90, 90), (1, 0, 0), (0, 0, -1)),
        ((0, 90, 90), (0, 0, 1), (0, 1, 0)),
        ((180, 0, 0), (0, 1, 0), (0, -1, 0)),
    ],
)
def test_rpy_maps_axes_as_written_by_hand(rpy_deg, point, expected):
    roll, pitch, yaw = (a * DEG for a in rpy_deg)
    assert np.allclose(rpy_to_matrix(roll, pitch, yaw) @ np.array(point, float), expected, atol=1e-12)
    t = Transform.from_rpy(roll, pitch, yaw)
    assert np.allclose(t.apply(point), expected, atol=1e-12)


@pytest.mark.parametrize(
    ("rotation", "expected_rpy_deg"),
    [
        (np.eye(3), (0, 0, 0)),
        (rz(30 * DEG), (0, 0, 30)),
        (ry(-40 * DEG), (0, -40, 0)),
        (rx(120 * DEG), (120, 0, 0)),
        (rz(10 * DEG) @ ry(20 * DEG) @ rx(30 * DEG), (30, 20, 10)),
        (rz(-150 * DEG) @ ry(60 * DEG) @ rx(-100 * DEG), (-100, 60, -150)),
    ],
    ids=["identity", "yaw30", "pitch-40", "roll120", "r30_p20_y10", "r-100_p60_y-150"],
)
def test_matrix_to_rpy_recovers_angles_of_elementary_products(rotation, expected_rpy_deg):
    assert np.allclose(np.degrees(matrix_to_rpy(rotation)), expected_rpy_deg, atol=1e-9)


def test_matrix_to_rpy_at_gimbal_lock_still_describes_the_same_rotation():
    rotation = rz(0.3) @ ry(math.pi / 2) @ rx(0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # SciPy warns that the angles are not unique here
        rpy = matrix_to_rpy(rotation)
    assert math.isclose(rpy[1], math.pi / 2, abs_tol=1e-6)
    assert np.allclose(rpy_to_matrix(*rpy), rotation, atol=1e-9)


@pytest.mark.parametrize(
    "bad_rotation",
    [
        np.diag([1.0, 1.0, -1.0]),  # reflection, det -1
        2.0 * np.eye(3),  # scaled: SciPy alone would orthonormalise it silently
        np.eye(4),
        np.stack([np.eye(3)] * 3),  # a stack of three is not one rotation
        np.full((3, 3), np.nan),
    ],
    ids=["det_minus_1", "scaled", "4x4", "stack_of_3", "nan"],
)
def test_matrix_to_rpy_rejects_what_is_not_one_rotation(bad_rotation):
    with pytest.raises(InputError):
        matrix_to_rpy(bad_rotation)


# ----- inverse -------------------------------------------------------------------------------------
@GEOMETRY_PROPERTY
@given(t=transforms())
def test_transform_times_its_inverse_is_identity_both_ways(t):
    assert np.allclose((t @ t.inverse()).matrix, np.eye(4), atol=1e-9)
    assert np.allclose((t.inverse() @ t).matrix, np.eye(4), atol=1e-9)


@GEOMETRY_PROPERTY
@given(t=transforms())
def test_double_inverse_gives_back_the_transform(t):
    assert np.allclose(t.inverse().inverse().matrix, t.matrix, atol=1e-12)


@GEOMETRY_PROPERTY
@given(t=transforms(), p=vec3)
def test_inverse_maps_points_back(t, p):
    assert np.allclose(t.inverse().apply(t.apply(p)), p, atol=1e-9)


@GEOMETRY_PROPERTY
@given(a=transforms(), b=transforms())
def test_inverse_of_product_is_product_of_inverses_reversed(a, b):
    assert np.allclose((a @ b).inverse().matrix, (b.inverse() @ a.inverse()).matrix, atol=1e-9)


def test_inverse_swaps_frame_names():
    t_base_cam = Transform.from_rpy(0.1, 0.2, 0.3, (1, 2, 3), to_frame="base", from_frame="cam")
    t_cam_base = t_base_cam.inverse()
    assert (t_cam_base.to_frame, t_cam_base.from_frame) == ("cam", "base")
    loop = t_base_cam @ t_cam_base
    assert (loop.to_frame, loop.from_frame) == ("base", "base")


# ----- composition and apply -----------------------------------------------------------------------
@GEOMETRY_PROPERTY
@given(a=transforms(), b=transforms(), c=transforms())
def test_composition_is_associative(a, b, c):
    assert np.allclose(((a @ b) @ c).matrix, (a @ (b @ c)).matrix, atol=1e-9)


@GEOMETRY_PROPERTY
@given(a=transforms(), b=transforms(), p=vec3)
def test_composed_transform_applies_right_operand_first(a, b, p):
    assert np.allclose((a @ b).apply(p), a.apply(b.apply(p)), atol=1e-9)
    assert np.allclose((a @ b).matrix, a.matrix @ b.matrix, atol=1e-9)


@GEOMETRY_PROPERTY
@given(t=transforms(), p=vec3)
def test_apply_on_one_point_equals_homogeneous_matrix_product(t, p):
    out = t.apply(p)
    assert out.shape == (3,)
    assert np.allclose(out, (t.matrix @ np.append(p, 1.0))[:3], atol=1e-12)
    assert np.array_equal(t @ p, out)  # `T @ p` is apply


@GEOMETRY_PROPERTY
@given(t=transforms(), pts=points_n3)
def test_apply_on_n_points_equals_applying_each_row(t, pts):
    out = t.apply(pts)
    assert out.shape == pts.shape
    for row_in, row_out in zip(pts, out):
        assert np.allclose(row_out, t.apply(row_in), atol=1e-12)


def test_apply_accepts_a_list_of_points():
    t = Transform.from_rt(np.eye(3), [1.0, 0.0, 0.0])
    assert np.array_equal(t.apply([[0, 0, 0], [1, 2, 3]]), [[1, 0, 0], [2, 2, 3]])


@pytest.mark.parametrize(
    "bad_points",
    [np.zeros(2), np.zeros(4), np.zeros((5, 2)), np.zeros((2, 2, 3)), np.float64(1.0), [[0, 0, 0], [1, 2]]],
    ids=["(2,)", "(4,)", "(5,2)", "(2,2,3)", "scalar", "ragged"],
)
def test_apply_rejects_points_of_the_wrong_shape(bad_points):
    with pytest.raises(InputError):
        Transform.identity().apply(bad_points)


# ----- named frames --------------------------------------------------------------------------------
def test_base_cam_is_base_gripper_times_gripper_cam():
    # The gripper sits at (0.5, 0, 0.3) in the base frame, yawed 90 deg (its x-axis is the base y-axis);
    # the camera is 0.1 m along the gripper's x-axis with the gripper's orientation.
    t_base_gripper = Transform.from_rpy(0, 0, 90 * DEG, (0.5, 0.0, 0.3), "base", "gripper")
    t_gripper_cam = Transform.from_rt(np.eye(3), (0.1, 0.0, 0.0), "gripper", "cam")

    t_base_cam = t_base_gripper @ t_gripper_cam

    assert (t_base_cam.to_frame, t_base_cam.from_frame) == ("base", "cam")
    assert np.allclose(t_base_cam.translation, (0.5, 0.1, 0.3), atol=1e-12)  # camera origin in base
    assert np.allclose(t_base_cam.rotation, rz(90 * DEG), atol=1e-12)
    # A point 1 m in front of the camera: (0.1, 0, 1) in the gripper frame, (0.5, 0.1, 1.3) in base.
    assert np.allclose(t_base_cam.apply((0.0, 0.0, 1.0)), (0.5, 0.1, 1.3), atol=1e-12)


def test_chaining_mismatched_frames_raises_input_error_naming_both():
    t_base_gripper = Transform.identity("base", "gripper")
    t_world_cam = Transform.identity("world", "cam")
    with pytest.raises(InputError, match="gripper.*world"):
        t_base_gripper @ t_world_cam


@pytest.mark.parametrize(
    ("left", "right", "expected_frames"),
    [
        (("base", "gripper"), (None, None), ("base", None)),
        ((None, None), ("gripper", "cam"), (None, "cam")),
        (("base", None), ("gripper", "cam"), ("base", "cam")),
        (("base", "gripper"), (None, "cam"), ("base", "cam")),
    ],
    ids=["unnamed_right", "unnamed_left", "left_from_unnamed", "right_to_unnamed"],
)
def test_chaining_with_an_unnamed_side_is_allowed_and_keeps_the_outer_names(left, right, expected_frames):
    product = Transform.identity(*left) @ Transform.identity(*right)
    assert (product.to_frame, product.from_frame) == expected_frames


# ----- validation ----------------------------------------------------------------------------------
_EYE3 = np.eye(3)  # read-only default of _matrix (evaluated once, as a default argument would be)


def _matrix(rotation=_EYE3, translation=(0.0, 0.0, 0.0), bottom=(0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    m[3] = bottom
    return m


_shear = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize(
    "bad_matrix",
    [
        _matrix(rotation=2.0 * np.eye(3)),
        _matrix(rotation=_shear),
        _matrix(rotation=np.diag([1.0, 1.0, -1.0])),
        _matrix(rotation=-np.eye(3)),
        _matrix(bottom=(0.0, 0.0, 0.0, 2.0)),
        _matrix(bottom=(1.0, 0.0, 0.0, 1.0)),
        _matrix(translation=(np.nan, 0.0, 0.0)),
        _matrix(translation=(np.inf, 0.0, 0.0)),
        _matrix(rotation=np.full((3, 3), np.nan)),
        np.eye(3),
        np.eye(4)[:3],
        np.eye(4).ravel(),
        np.eye(5),
        [[1, 0, 0, 0], [0, 1, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
    ],
    ids=[
        "scaled", "shear", "det_minus_1_reflection", "point_inversion_det_minus_1", "bottom_w_2",
        "bottom_not_zero", "nan_translation", "inf_translation", "nan_rotation", "3x3", "3x4", "16",
        "5x5", "ragged",
    ],
)
def test_transform_rejects_matrices_that_are_not_rigid_transforms(bad_matrix):
    with pytest.raises(InputError):
        Transform(bad_matrix)


def test_transform_accepts_rotation_within_tolerance_of_orthonormal():
    rotation = rz(0.3) + 1e-9  # float noise, as from a file with 9 decimals
    assert np.allclose(Transform(_matrix(rotation=rotation)).rotation, rotation)


_INVALID_CONSTRUCTIONS = [
    (lambda: Transform.from_rt(np.diag([1.0, -1.0, 1.0]), [0, 0, 0]), "det -1"),
    (lambda: Transform.from_rt(1.01 * np.eye(3), [0, 0, 0]), "not orthonormal"),
    (lambda: Transform.from_rt(np.eye(2), [0, 0, 0]), "rotation shape"),
    (lambda: Transform.from_rt(np.eye(3), [0, 0]), "translation length 2"),
    (lambda: Transform.from_rt(np.eye(3), [0, 0, 0, 0]), "translation length 4"),
    (lambda: Transform.from_rt(np.eye(3), [0, np.nan, 0]), "nan translation"),
    (lambda: Transform.from_rvec_tvec([0, 0, 0, 0], [0, 0, 0]), "rvec length 4"),
    (lambda: Transform.from_rvec_tvec([np.nan, 0, 0], [0, 0, 0]), "nan rvec"),
    (lambda: Transform.from_rvec_tvec([0, 0, 0], [0, 0]), "tvec length 2"),
    (lambda: Transform.from_quaternion([0, 0, 0, 0], [0, 0, 0]), "zero quaternion"),
    (lambda: Transform.from_quaternion([0, 0, 0, np.nan], [0, 0, 0]), "nan quaternion"),
    (lambda: Transform.from_quaternion([0, 0, 1], [0, 0, 0]), "quaternion length 3"),
    (lambda: Transform.from_rpy(np.nan, 0, 0), "nan roll"),
    (lambda: Transform.from_rpy(0, 0, 0, translation=(0, 0)), "rpy translation length 2"),
]


@pytest.mark.parametrize(
    "make", [make for make, _ in _INVALID_CONSTRUCTIONS], ids=[why for _, why in _INVALID_CONSTRUCTIONS]
)
def test_constructors_reject_invalid_input_with_input_error(make):
    with pytest.raises(InputError):
        make()


def test_input_error_is_also_a_value_error():
    with pytest.raises(ValueError):
        Transform(np.eye(3))


# ----- immutability and aliasing ---------------------------------------------------------------------
def test_transform_matrix_and_views_are_read_only():
    t = Transform.from_rpy(0.1, 0.2, 0.3, (1, 2, 3))
    for array in (t.matrix, t.rotation, t.translation):
        assert not array.flags.writeable
        with pytest.raises(ValueError):
            array[0] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.matrix = np.eye(4)  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.to_frame = "elsewhere"  # type: ignore[misc]


def test_transform_does_not_alias_the_callers_arrays():
    m = _matrix(rotation=rz(0.5), translation=(1.0, 2.0, 3.0))
    t = Transform(m)
    rotation, translation = rz(0.5), np.array([1.0, 2.0, 3.0])
    t_rt = Transform.from_rt(rotation, translation)
    expected = m.copy()

    m[:3, 3] = 99.0
    rotation[:] = 0.0
    translation[:] = 99.0

    assert m.flags.writeable  # the caller's array is left writable: it was copied, not frozen
    assert np.array_equal(t.matrix, expected)
    assert np.array_equal(t_rt.matrix, expected)


def test_as_rvec_tvec_returns_arrays_the_caller_may_change_without_changing_the_transform():
    t = Transform.from_rvec_tvec([0.1, 0.2, 0.3], [1.0, 2.0, 3.0])
    rvec, tvec = t.as_rvec_tvec()
    rvec[:] = 0.0
    tvec[:] = 0.0
    assert np.array_equal(t.translation, [1.0, 2.0, 3.0])
    assert np.allclose(t.as_rvec_tvec()[0], [0.1, 0.2, 0.3])


# ----- equality and hashing ------------------------------------------------------------------------
def test_equal_transforms_compare_and_hash_equal_and_names_count():
    a = Transform.from_rpy(0.1, 0.2, 0.3, (1, 2, 3), "base", "cam")
    b = Transform(a.matrix.copy(), "base", "cam")
    assert a == b and hash(a) == hash(b)
    assert a != Transform(a.matrix, "base", "tool")
    assert a != Transform(a.matrix)
    assert len({a, b}) == 1


def test_negative_zero_entries_do_not_break_the_hash_contract():
    with_negative_zero = Transform.from_rt(np.eye(3), [-0.0, 0.0, -0.0])
    identity = Transform.identity()
    assert with_negative_zero == identity
    assert hash(with_negative_zero) == hash(identity)
    assert identity in {with_negative_zero}


def test_repr_names_frames_and_shows_metres_and_degrees():
    t = Transform.from_rpy(0, 0, 90 * DEG, (0.5, 0.0, 0.3), "base", "gripper")
    text = repr(t)
    assert "T_base_gripper" in text
    assert "xyz_m=[0.5, 0.0, 0.3]" in text
    assert "rpy_deg=[0.0, 0.0, 90.0]" in text


# ----- distance_to ---------------------------------------------------------------------------------
def test_distance_to_returns_known_translation_and_angle():
    a = Transform.from_rpy(0.2, -0.4, 1.0, (1.0, 2.0, 3.0))
    axis = np.array([1.0, 2.0, -2.0])
    b = Transform.from_rt(a.rotation @ axis_angle_matrix(axis, 0.25), a.translation + (0.3, 0.4, 0.0))
    dt, angle = a.distance_to(b)
    assert math.isclose(dt, 0.5, abs_tol=1e-12)
    assert math.isclose(angle, 0.25, abs_tol=1e-12)
    assert np.allclose(b.distance_to(a), (dt, angle), atol=1e-12)  # symmetric


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-7, 1e-4, 0.5, 2.0, math.pi - 1e-6, math.pi])
def test_distance_to_angle_is_exact_from_zero_to_pi(angle):
    a = Transform.from_rpy(0.3, 0.1, -0.7, (0.0, 0.0, 0.0))
    b = Transform.from_rt(a.rotation @ axis_angle_matrix([0.0, 1.0, 1.0], angle), a.translation)
    _, measured = a.distance_to(b)
    assert math.isclose(measured, angle, rel_tol=1e-6, abs_tol=1e-12)


@GEOMETRY_PROPERTY
@given(t=transforms())
def test_distance_from_a_pose_to_itself_is_zero(t):
    dt, angle = t.distance_to(t)
    assert dt == 0.0
    assert angle < 1e-12
