"""SE(3) rigid transforms following the ``T_a_b`` convention (see :mod:`robosight.geometry`)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from robosight.errors import InputError

_ORTHO_TOL = 1e-6


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """Rotation matrix ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (intrinsic Z-Y-X), angles in radians.

    A yaw of 90 degrees turns x into y, a roll of 90 degrees turns y into z:

    >>> import math
    >>> (rpy_to_matrix(0.0, 0.0, math.pi / 2) @ [1.0, 0.0, 0.0]).round(9).tolist()
    [0.0, 1.0, 0.0]
    >>> (rpy_to_matrix(math.pi / 2, 0.0, 0.0) @ [0.0, 1.0, 0.0]).round(9).tolist()
    [0.0, 0.0, 1.0]
    """
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


def matrix_to_rpy(rotation: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`rpy_to_matrix`: returns ``[roll, pitch, yaw]`` in radians.

    Pitch is in ``[-pi/2, pi/2]``; at pitch = +-pi/2 (gimbal lock) SciPy sets roll to 0 and warns.
    Raises :class:`InputError` unless ``rotation`` is one finite, proper 3x3 rotation matrix.

    >>> np.degrees(matrix_to_rpy([[0, -1, 0], [1, 0, 0], [0, 0, 1]])).round(6).tolist()  # x -> y: yaw 90
    [0.0, 0.0, 90.0]
    """
    # Validate: SciPy would silently orthonormalise a scaled matrix, and a stack of three matrices would
    # unpack into three rows of angles that are not roll/pitch/yaw at all.
    r = _as_rotation_matrix(rotation, "rotation")
    yaw, pitch, roll = Rotation.from_matrix(r).as_euler("ZYX")
    return np.array([roll, pitch, yaw])


def _as_float_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:  # ragged nested lists, strings, objects
        raise InputError(f"{name} must be a numeric array: {exc}") from exc


def _as_rotation_matrix(rotation: ArrayLike, name: str) -> NDArray[np.float64]:
    r = _as_float_array(rotation, name)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise InputError(f"{name} must be a finite 3x3 rotation matrix, got shape {r.shape}")
    if np.abs(r @ r.T - np.eye(3)).max() > _ORTHO_TOL or np.linalg.det(r) < 0:
        raise InputError(f"{name} is not a proper rotation (orthonormal with det +1)")
    return r


@dataclass(frozen=True)
class Transform:
    """A rigid transform ``T_a_b`` (4x4, float64): ``p_a = T_a_b.apply(p_b)``.

    ``to_frame`` (``a``) and ``from_frame`` (``b``) are optional names. When both operands of ``@`` carry
    names, ``T_a_b @ T_c_d`` requires ``b == c`` and raises :class:`InputError` otherwise.
    Construction validates that the matrix is a proper rigid transform.

    A marker 0.5 m in front of a camera that sits 1 m above the base: the base sees it 1.5 m up.

    >>> T_base_cam = Transform.from_rt(np.eye(3), [0.1, 0.0, 1.0], "base", "cam")
    >>> T_cam_marker = Transform.from_rt(np.eye(3), [0.0, 0.0, 0.5], "cam", "marker")
    >>> T_base_cam @ T_cam_marker
    Transform(T_base_marker, xyz_m=[0.1, 0.0, 1.5], rpy_deg=[0.0, 0.0, 0.0])
    >>> T_cam_marker @ T_base_cam
    Traceback (most recent call last):
    ...
    robosight.errors.InputError: cannot chain T_cam_marker @ T_base_cam: 'marker' != 'base'
    """

    matrix: NDArray[np.float64]
    to_frame: str | None = None
    from_frame: str | None = None
    _validated: bool = field(default=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Private copy: frozen means nobody mutates it, including through the caller's array.
        m = _as_float_array(self.matrix, "Transform matrix").copy()
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise InputError(f"Transform matrix must be a finite 4x4 array, got shape {m.shape}")
        if not self._validated:
            _as_rotation_matrix(m[:3, :3], "Transform rotation")
            if np.abs(m[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-9:
                raise InputError("Transform matrix bottom row must be [0, 0, 0, 1]")
        m[3] = [0.0, 0.0, 0.0, 1.0]
        m.setflags(write=False)
        object.__setattr__(self, "matrix", m)

    # ----- constructors -------------------------------------------------------------------------
    @classmethod
    def of_rigid(cls, matrix: ArrayLike, to_frame: str | None = None, from_frame: str | None = None) -> Transform:
        """From a 4x4 matrix the caller knows is rigid (a product of rigid transforms, e.g. forward
        kinematics): the orthonormality check is skipped, finiteness and shape are still checked."""
        return cls(np.asarray(matrix, dtype=np.float64), to_frame, from_frame, _validated=True)

    @classmethod
    def identity(cls, to_frame: str | None = None, from_frame: str | None = None) -> Transform:
        return cls(np.eye(4), to_frame, from_frame, _validated=True)

    @classmethod
    def from_rt(
        cls,
        rotation: ArrayLike,
        translation: ArrayLike,
        to_frame: str | None = None,
        from_frame: str | None = None,
    ) -> Transform:
        """From a 3x3 rotation matrix and a translation (metres)."""
        r = _as_rotation_matrix(rotation, "rotation")
        t = np.asarray(translation, dtype=np.float64).reshape(-1)
        if t.shape != (3,):
            raise InputError(f"translation must have 3 elements, got {t.size}")
        m = np.eye(4)
        m[:3, :3] = r
        m[:3, 3] = t
        return cls(m, to_frame, from_frame, _validated=True)

    @classmethod
    def from_rvec_tvec(
        cls,
        rvec: ArrayLike,
        tvec: ArrayLike,
        to_frame: str | None = None,
        from_frame: str | None = None,
    ) -> Transform:
        """From OpenCV's rotation vector (axis * angle, radians) and translation (metres)."""
        rv = np.asarray(rvec, dtype=np.float64).reshape(-1)
        if rv.shape != (3,):
            raise InputError(f"rvec must have 3 elements, got {rv.size}")
        return cls.from_rt(Rotation.from_rotvec(rv).as_matrix(), tvec, to_frame, from_frame)

    @classmethod
    def from_quaternion(
        cls,
        quaternion_xyzw: ArrayLike,
        translation: ArrayLike,
        to_frame: str | None = None,
        from_frame: str | None = None,
    ) -> Transform:
        """From a quaternion ``(x, y, z, w)`` (normalised here; must not be zero) and a translation."""
        q = np.asarray(quaternion_xyzw, dtype=np.float64).reshape(-1)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-12:
            raise InputError("quaternion must be 4 finite numbers (x, y, z, w), not all zero")
        return cls.from_rt(Rotation.from_quat(q).as_matrix(), translation, to_frame, from_frame)

    @classmethod
    def from_rpy(
        cls,
        roll: float,
        pitch: float,
        yaw: float,
        translation: ArrayLike = (0.0, 0.0, 0.0),
        to_frame: str | None = None,
        from_frame: str | None = None,
    ) -> Transform:
        """From intrinsic Z-Y-X Euler angles (radians) and a translation (metres).

        Turned 90 degrees about z and moved 1 m along x: the robot's x axis points along the world's y.

        >>> import math
        >>> T = Transform.from_rpy(0.0, 0.0, math.pi / 2, [1.0, 0.0, 0.0], "world", "robot")
        >>> T
        Transform(T_world_robot, xyz_m=[1.0, 0.0, 0.0], rpy_deg=[0.0, 0.0, 90.0])
        >>> T.apply([1.0, 0.0, 0.0]).round(9).tolist()
        [1.0, 1.0, 0.0]
        """
        return cls.from_rt(rpy_to_matrix(roll, pitch, yaw), translation, to_frame, from_frame)

    # ----- accessors ----------------------------------------------------------------------------
    @property
    def rotation(self) -> NDArray[np.float64]:
        """3x3 rotation matrix (read-only view)."""
        return self.matrix[:3, :3]

    @property
    def translation(self) -> NDArray[np.float64]:
        """Translation in metres, shape (3,) (read-only view)."""
        return self.matrix[:3, 3]

    def as_rvec_tvec(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """OpenCV's (rvec, tvec), each shape (3,)."""
        return Rotation.from_matrix(self.rotation).as_rotvec(), self.translation.copy()

    def as_quaternion(self) -> NDArray[np.float64]:
        """Quaternion ``(x, y, z, w)`` with ``w >= 0`` (the canonical one of the two)."""
        return Rotation.from_matrix(self.rotation).as_quat(canonical=True)

    def as_rpy(self) -> NDArray[np.float64]:
        """``[roll, pitch, yaw]`` radians, intrinsic Z-Y-X (see :func:`matrix_to_rpy`).

        >>> Transform.from_rpy(0.1, -0.2, 0.3).as_rpy().round(9).tolist()
        [0.1, -0.2, 0.3]
        """
        return matrix_to_rpy(self.rotation)

    # ----- algebra ------------------------------------------------------------------------------
    def inverse(self) -> Transform:
        """``T_b_a`` from ``T_a_b``; the frame names swap.

        >>> import math
        >>> T_world_robot = Transform.from_rpy(0.0, 0.0, math.pi / 2, [1.0, 0.0, 0.0], "world", "robot")
        >>> T_robot_world = T_world_robot.inverse()
        >>> T_robot_world.to_frame, T_robot_world.from_frame
        ('robot', 'world')
        >>> T_robot_world.apply([1.0, 1.0, 0.0]).round(9).tolist()  # the world point 1 m along the robot's x
        [1.0, 0.0, 0.0]
        """
        r = self.rotation
        m = np.eye(4)
        m[:3, :3] = r.T
        m[:3, 3] = -r.T @ self.translation
        return Transform(m, self.from_frame, self.to_frame, _validated=True)

    def __matmul__(self, other: Any) -> Any:
        if isinstance(other, Transform):
            if (
                self.from_frame is not None
                and other.to_frame is not None
                and self.from_frame != other.to_frame
            ):
                raise InputError(
                    f"cannot chain T_{self.to_frame}_{self.from_frame} @ "
                    f"T_{other.to_frame}_{other.from_frame}: '{self.from_frame}' != '{other.to_frame}'"
                )
            m = self.matrix @ other.matrix
            # Re-orthonormalise cheaply against drift in long chains.
            u, _, vt = np.linalg.svd(m[:3, :3])
            m[:3, :3] = u @ vt
            return Transform(m, self.to_frame, other.from_frame, _validated=True)
        return self.apply(other)

    def apply(self, points: ArrayLike) -> NDArray[np.float64]:
        """Map points from ``from_frame`` to ``to_frame``. ``points``: (3,) or (N, 3) metres."""
        p = _as_float_array(points, "points")
        if p.shape[-1:] != (3,) or p.ndim > 2:
            raise InputError(f"points must have shape (3,) or (N, 3), got {p.shape}")
        return p @ self.rotation.T + self.translation

    def distance_to(self, other: Transform) -> tuple[float, float]:
        """(translation difference in metres, rotation angle of ``self^-1 @ other`` in radians)."""
        dt = float(np.linalg.norm(self.translation - other.translation))
        # Not arccos((trace - 1) / 2): near zero that loses half the digits (a pose is ~5e-8 rad from
        # itself); SciPy's magnitude goes through atan2 and stays exact at both ends.
        angle = float(Rotation.from_matrix(self.rotation.T @ other.rotation).magnitude())
        return dt, angle

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Transform):
            return NotImplemented
        return (
            bool(np.array_equal(self.matrix, other.matrix))
            and self.to_frame == other.to_frame
            and self.from_frame == other.from_frame
        )

    def __hash__(self) -> int:
        # + 0.0 turns -0.0 into 0.0: __eq__ holds them equal, so their hashes must match too.
        return hash(((self.matrix + 0.0).tobytes(), self.to_frame, self.from_frame))

    def __repr__(self) -> str:
        name = f"T_{self.to_frame or '?'}_{self.from_frame or '?'}"
        t = np.round(self.translation, 4).tolist()
        with warnings.catch_warnings():  # a repr must not warn about gimbal lock
            warnings.simplefilter("ignore", UserWarning)
            rpy = np.round(np.degrees(self.as_rpy()), 2).tolist()
        return f"Transform({name}, xyz_m={t}, rpy_deg={rpy})"
