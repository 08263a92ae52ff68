"""Denavit-Hartenberg chains and their forward kinematics, vectorized over a batch of joint vectors.

Conventions
-----------
A :class:`DHChain` has ``n`` joints and ``n + 1`` link frames: frame 0 is the base (``"base"``), frame
``i`` is attached to link ``i`` (the link that joint ``i`` moves, ``i = 1..n``). Each :class:`DHLink`
row holds ``(a, alpha, d, theta_offset)`` in metres and radians, and the joint variable ``q_i`` enters as

* revolute:  ``theta_i = q_i + theta_offset_i``, ``d_i`` constant;
* prismatic: ``d_i = q_i + d`` (the row's ``d`` is the offset), ``theta_i = theta_offset_i``.

``convention`` says how a row builds ``T_{i-1,i}`` (the pose of frame ``i`` in frame ``i-1``):

* ``"standard"`` (Denavit-Hartenberg 1955, Spong, Corke's ``DHRobot``)::

      T_{i-1,i} = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)

  Joint ``i`` turns about (slides along) the z axis of frame ``i-1``; frame ``i`` sits at the far end of
  link ``i``.
* ``"modified"`` (Craig 1986, proximal): row ``i`` holds ``(a_{i-1}, alpha_{i-1}, d_i, theta_i)``::

      T_{i-1,i} = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)

  Joint ``i`` turns about the z axis of frame ``i`` itself.

``T_last_end`` (default identity) places the end-effector / tool frame on the last link; modified-DH
tables need it to reach the same flange frame a standard table ends in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.checks import check_number
from robosight.errors import InputError, ParameterError
from robosight.geometry import Transform

JointType = Literal["revolute", "prismatic"]
Convention = Literal["standard", "modified"]

JOINT_TYPES: tuple[str, ...] = ("revolute", "prismatic")
CONVENTIONS: tuple[str, ...] = ("standard", "modified")

#: Name of link frame 0 in every chain.
BASE_LINK = "base"

#: The :data:`robosight.checks.NUMBERS` entry each DH number is checked against (joint limits: by joint type).
DH_NUMBER_CHECKS: dict[str, str] = {"a": "dh_a_m", "alpha": "angle_rad", "d": "dh_d_m", "theta_offset": "angle_rad"}
LIMIT_CHECKS: dict[str, str] = {"revolute": "angle_rad", "prismatic": "dh_d_m"}


@dataclass(frozen=True)
class DHLink:
    """One DH row and its joint: ``a``, ``d`` metres; ``alpha``, ``theta_offset`` radians; joint limits
    ``q_min <= q <= q_max`` in radians (revolute) or metres (prismatic).

    Raises :class:`InputError` on an empty name or the name ``"base"``, an unknown ``joint_type`` or
    ``q_min >= q_max``, and its :class:`~robosight.errors.ParameterError` (``field`` = the attribute, e.g.
    ``"d"``) on a number that is not finite or outside its range in :data:`robosight.checks.NUMBERS`
    (:data:`DH_NUMBER_CHECKS`; limits ``angle_rad`` or, prismatic, ``dh_d_m``): a ``d`` of 1e300 would
    make every pose downstream inf / NaN.
    """

    name: str
    a: float
    alpha: float
    d: float
    theta_offset: float = 0.0
    joint_type: JointType = "revolute"
    q_min: float = -math.pi
    q_max: float = math.pi

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"link name must be a non-empty string, got {self.name!r}")
        if self.name == BASE_LINK:
            raise InputError(f"link name '{BASE_LINK}' is reserved for frame 0")
        if self.joint_type not in JOINT_TYPES:
            raise InputError(f"link {self.name}: joint_type must be one of {JOINT_TYPES}, got {self.joint_type!r}")
        for key in ("a", "alpha", "d", "theta_offset", "q_min", "q_max"):
            check = DH_NUMBER_CHECKS.get(key, LIMIT_CHECKS[self.joint_type])
            try:
                v = check_number(check, getattr(self, key))
            except ParameterError as exc:
                raise ParameterError(key, f"{exc.problem} (link {self.name})") from None
            object.__setattr__(self, key, float(v))
        if not self.q_min < self.q_max:
            raise InputError(f"link {self.name}: q_min ({self.q_min}) must be below q_max ({self.q_max})")


@dataclass(frozen=True, eq=False)
class DHChain:
    """A serial chain of :class:`DHLink` rows (see the module docstring for the formulas).

    ``T_world_base`` places the base in a world frame (not used by :meth:`fk`, which is base-relative).
    Raises :class:`InputError` on no links, duplicate link names or an unknown convention.

    A planar arm with links of 0.3 m and 0.2 m: at ``q = (90, -90)`` degrees the elbow is at (0, 0.3)
    and the hand, turned back to the base's x, at (0.2, 0.3):

    >>> links = (DHLink("upper", a=0.3, alpha=0.0, d=0.0), DHLink("fore", a=0.2, alpha=0.0, d=0.0))
    >>> arm = DHChain("planar", links, "standard")
    >>> arm.link_names, arm.n_joints
    (('base', 'upper', 'fore'), 2)
    >>> (arm.fk([math.pi / 2, -math.pi / 2])[:, :3, 3].round(9) + 0.0).tolist()  # frames 0, 1, 2
    [[0.0, 0.0, 0.0], [0.0, 0.3, 0.0], [0.2, 0.3, 0.0]]
    >>> (arm.fk_end([math.pi / 2, -math.pi / 2])[:3, 0].round(9) + 0.0).tolist()  # the hand's x axis
    [1.0, 0.0, 0.0]
    """

    name: str
    links: tuple[DHLink, ...]
    convention: Convention
    T_world_base: Transform = field(default_factory=lambda: Transform.identity("world", BASE_LINK))
    T_last_end: Transform = field(default_factory=Transform.identity)
    # Parameter columns (n,), read-only, for the vectorized kinematics.
    _a: NDArray[np.float64] = field(init=False, repr=False)
    _alpha: NDArray[np.float64] = field(init=False, repr=False)
    _d: NDArray[np.float64] = field(init=False, repr=False)
    _offset: NDArray[np.float64] = field(init=False, repr=False)
    _prismatic: NDArray[np.bool_] = field(init=False, repr=False)
    _q_min: NDArray[np.float64] = field(init=False, repr=False)
    _q_max: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"chain name must be a non-empty string, got {self.name!r}")
        links = tuple(self.links)
        if not links or not all(isinstance(k, DHLink) for k in links):
            raise InputError("a DHChain needs a non-empty sequence of DHLink rows")
        names = [k.name for k in links]
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise InputError(f"duplicate link name '{dup}'")
        if self.convention not in CONVENTIONS:
            raise InputError(f"convention must be 'standard' or 'modified', got {self.convention!r}")
        for key in ("T_world_base", "T_last_end"):
            if not isinstance(getattr(self, key), Transform):
                raise InputError(f"{key} must be a Transform")
        object.__setattr__(self, "links", links)
        cols = {
            "_a": [k.a for k in links],
            "_alpha": [k.alpha for k in links],
            "_d": [k.d for k in links],
            "_offset": [k.theta_offset for k in links],
            "_prismatic": [k.joint_type == "prismatic" for k in links],
            "_q_min": [k.q_min for k in links],
            "_q_max": [k.q_max for k in links],
        }
        for key, values in cols.items():
            arr = np.array(values, dtype=bool if key == "_prismatic" else np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DHChain):
            return NotImplemented
        return (
            self.name == other.name
            and self.links == other.links
            and self.convention == other.convention
            and np.array_equal(self.T_world_base.matrix, other.T_world_base.matrix)
            and np.array_equal(self.T_last_end.matrix, other.T_last_end.matrix)
        )

    __hash__ = object.__hash__

    # ----- structure -----------------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.links)

    @property
    def link_names(self) -> tuple[str, ...]:
        """``("base", link_1, ..., link_n)``: the names of frames 0..n."""
        return (BASE_LINK,) + tuple(k.name for k in self.links)

    def link_index(self, name: str) -> int:
        """Frame index (0 = base) of link ``name``; :class:`InputError` if the chain has no such link."""
        names = self.link_names
        if name not in names:
            raise InputError(f"chain '{self.name}' has no link '{name}' (links: {', '.join(names)})")
        return names.index(name)

    @property
    def q_min(self) -> NDArray[np.float64]:
        """Lower joint limits (n,), radians / metres."""
        return self._q_min

    @property
    def q_max(self) -> NDArray[np.float64]:
        """Upper joint limits (n,), radians / metres."""
        return self._q_max

    @property
    def prismatic(self) -> NDArray[np.bool_]:
        """Which joints are prismatic, (n,) bool."""
        return self._prismatic

    def clip(self, q: ArrayLike) -> NDArray[np.float64]:
        """``q`` (..., n) clipped to the joint limits."""
        return np.clip(self._joints(q), self._q_min, self._q_max)

    # ----- kinematics ----------------------------------------------------------------------------
    def _joints(self, q: ArrayLike) -> NDArray[np.float64]:
        try:
            qq = np.asarray(q, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"joint vector must be numeric: {exc}") from None
        if qq.ndim == 0 or qq.shape[-1] != self.n_joints:
            raise InputError(f"joint vector must have shape (..., {self.n_joints}), got {qq.shape}")
        return qq

    def link_transforms(self, q: ArrayLike) -> NDArray[np.float64]:
        """``T_{i-1,i}`` for i = 1..n, shape (..., n, 4, 4), from joint values ``q`` (..., n)."""
        qq = self._joints(q)
        theta = np.where(self._prismatic, self._offset, qq + self._offset)
        d = np.where(self._prismatic, qq + self._d, self._d)
        a = np.broadcast_to(self._a, theta.shape)
        ct, st = np.cos(theta), np.sin(theta)
        ca = np.broadcast_to(np.cos(self._alpha), theta.shape)
        sa = np.broadcast_to(np.sin(self._alpha), theta.shape)
        A = np.zeros(theta.shape + (4, 4))
        if self.convention == "standard":
            # Rz(theta) Tz(d) Tx(a) Rx(alpha)
            A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 0, 3] = ct, -st * ca, st * sa, a * ct
            A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st, ct * ca, -ct * sa, a * st
            A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = sa, ca, d
        else:
            # Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)
            A[..., 0, 0], A[..., 0, 1], A[..., 0, 3] = ct, -st, a
            A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st * ca, ct * ca, -sa, -sa * d
            A[..., 2, 0], A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = st * sa, ct * sa, ca, ca * d
        A[..., 3, 3] = 1.0
        return A

    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """``T_base_link_i`` for i = 0..n, shape (..., n + 1, 4, 4); index 0 is the identity (the base).

        ``q`` (..., n): joint values, radians (revolute) / metres (prismatic), any leading batch shape.
        Limits are not applied (see :meth:`clip`). Raises :class:`InputError` on a wrong last dimension.
        """
        A = self.link_transforms(q)
        out = np.empty(A.shape[:-3] + (self.n_joints + 1, 4, 4))
        out[..., 0, :, :] = np.eye(4)
        for i in range(self.n_joints):
            out[..., i + 1, :, :] = out[..., i, :, :] @ A[..., i, :, :]
        return out

    def fk_end(self, q: ArrayLike) -> NDArray[np.float64]:
        """``T_base_end`` (..., 4, 4): the last link frame times ``T_last_end``."""
        return self.fk(q)[..., -1, :, :] @ self.T_last_end.matrix

    def joint_axes(self, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Each joint's axis line in the base frame: ``(points, directions)``, each (..., n, 3).

        ``directions`` are unit vectors (the joint's z axis: of frame ``i-1`` in the standard convention,
        of frame ``i`` in the modified one); ``points`` lie on the axis (that frame's origin). A revolute
        joint turns positively about its direction (right hand); a prismatic one slides along it.
        """
        return self.axes_from_fk(self.fk(q))

    def axes_from_fk(self, T: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Joint origins and unit axes (each (..., n, 3), base frame) from the link transforms ``T``
        (..., n+1, 4, 4) that :meth:`fk` returned (so a caller that has them skips a second FK)."""
        frames = T[..., :-1, :, :] if self.convention == "standard" else T[..., 1:, :, :]
        return frames[..., :3, 3], frames[..., :3, 2]

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Geometric Jacobian of the end frame (``T_base_end``) in the base frame, (..., 6, n): rows
        ``(vx, vy, vz, wx, wy, wz)`` (m/s, rad/s) per unit joint rate, the velocity taken at the end
        frame's origin.

        The planar arm of :class:`DHChain` stretched along x: unit joint rates move the hand along y at
        0.5 m/s (both links) and 0.2 m/s (the last one), and turn it about z at 1 rad/s each:

        >>> links = (DHLink("upper", a=0.3, alpha=0.0, d=0.0), DHLink("fore", a=0.2, alpha=0.0, d=0.0))
        >>> J = DHChain("planar", links, "standard").jacobian([0.0, 0.0])
        >>> (J.round(9) + 0.0).tolist()
        [[0.0, 0.0], [0.5, 0.2], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]
        """
        T = self.fk(q)
        p_end = (T[..., -1, :, :] @ self.T_last_end.matrix)[..., :3, 3]
        o, z = self.axes_from_fk(T)
        rev = ~self._prismatic
        lin = np.where(rev[:, None], np.cross(z, p_end[..., None, :] - o), z)
        ang = np.where(rev[:, None], z, 0.0)
        return np.concatenate([np.swapaxes(lin, -1, -2), np.swapaxes(ang, -1, -2)], axis=-2)

    def joints_moving(self, link: int) -> NDArray[np.bool_]:
        """Which joints move frame ``link`` (0..n) relative to the base, (n,) bool: joints 1..link."""
        return np.arange(1, self.n_joints + 1) <= link
