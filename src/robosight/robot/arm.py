"""An arm as data: a :class:`~robosight.robot.dh.DHChain` plus where its markers are mounted. Its YAML
file format (:func:`load_arm` / :func:`save_arm`) lives in :mod:`robosight.robot.arm_file`; both are
importable from here too.

Frames: link frames are the DH frames of the chain (``"base"`` = frame 0, then each link's name). A
marker mount gives ``T_link_marker``: the marker's frame (robosight's marker convention: origin at the
centre, x right and y up as printed, z out of the face; corners TL, TR, BR, BL) in its link's frame.
A body mount gives ``T_link_body`` for a whole :class:`~robosight.markers.MarkerBody`.

Joint values: the ``q`` every estimator and :meth:`ArmDescription.fk` speak is the robot's own joint
reading. ``joint_zero_offsets`` (n,) is a calibrated correction added before the DH table:
``theta_i = q_i + joint_zero_offsets_i + theta_offset_i`` (prismatic: ``d_i = q_i + offset_i + d``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robosight.checks import check_number
from robosight.errors import InputError, ParameterError, require_int
from robosight.geometry import Transform
from robosight.markers.body import MarkerBody
from robosight.markers.dictionary import canonical_name, dictionary_size
from robosight.markers.pose import marker_object_points
from robosight.robot.dh import LIMIT_CHECKS, DHChain


@dataclass(frozen=True)
class MarkerMount:
    """One square marker ``marker_id`` (side ``marker_length_m``) fixed on link ``link`` at ``T_link_marker``.

    Raises :class:`InputError` on a negative id or a ``T_link_marker`` that is not a Transform, and
    :class:`~robosight.errors.ParameterError` on a length outside ``marker_length_m``'s range
    (:data:`robosight.checks.NUMBERS`)."""

    link: str
    marker_id: int
    marker_length_m: float
    T_link_marker: Transform

    def __post_init__(self) -> None:
        object.__setattr__(self, "marker_id", require_int("marker_id", self.marker_id, 0))
        try:
            L = check_number("marker_length_m", self.marker_length_m)
        except ParameterError as exc:
            raise ParameterError("marker_length_m", f"{exc.problem} (marker {self.marker_id})") from None
        object.__setattr__(self, "marker_length_m", float(L))
        if not isinstance(self.T_link_marker, Transform):
            raise InputError(f"marker {self.marker_id}: T_link_marker must be a Transform")


@dataclass(frozen=True)
class BodyMount:
    """A rigid :class:`~robosight.markers.MarkerBody` fixed on link ``link`` at ``T_link_body``."""

    link: str
    body: MarkerBody
    T_link_body: Transform

    def __post_init__(self) -> None:
        if not isinstance(self.body, MarkerBody):
            raise InputError("BodyMount.body must be a MarkerBody")
        if not isinstance(self.T_link_body, Transform):
            raise InputError(f"body {self.body.name}: T_link_body must be a Transform")


Mount = Union[MarkerMount, BodyMount]


@dataclass(frozen=True, eq=False)
class ArmDescription:
    """A DH chain and its marker mounts (see the module docstring for frames and ``joint_zero_offsets``).

    Raises :class:`InputError` on a mount on a link the chain does not have, a marker id used twice or
    outside ``dictionary``, a body of another dictionary, or ``joint_zero_offsets`` of the wrong shape or
    outside its joint's range (``angle_rad``, prismatic ``dh_d_m`` of :data:`robosight.checks.NUMBERS`).
    Links without markers are allowed here; :func:`load_arm` checks them (``allow_unmarked``).
    """

    chain: DHChain
    dictionary: str
    mounts: tuple[Mount, ...] = ()
    joint_zero_offsets: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    allow_unmarked: tuple[str, ...] = ()
    # Flat marker table, sorted by id: ids (M,), link index (M,), lengths (M,), T_link_marker (M, 4, 4),
    # corners in the link frame (M, 4, 3).
    _ids: NDArray[np.int64] = field(init=False, repr=False)
    _link_idx: NDArray[np.intp] = field(init=False, repr=False)
    _lengths: NDArray[np.float64] = field(init=False, repr=False)
    _T_link_marker: NDArray[np.float64] = field(init=False, repr=False)
    _corners: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:  # noqa: C901
        if not isinstance(self.chain, DHChain):
            raise InputError("ArmDescription.chain must be a DHChain")
        canonical = canonical_name(str(self.dictionary))
        size = dictionary_size(canonical)
        object.__setattr__(self, "dictionary", canonical)
        mounts = tuple(self.mounts)
        names = self.chain.link_names
        rows: dict[int, tuple[int, float, NDArray[np.float64]]] = {}
        for k, m in enumerate(mounts):
            if not isinstance(m, (MarkerMount, BodyMount)):
                raise InputError(f"mounts[{k}] must be a MarkerMount or BodyMount, got {type(m).__name__}")
            if m.link not in names:
                raise InputError(f"mounts[{k}]: link '{m.link}' is not in chain '{self.chain.name}' ({', '.join(names)})")
            li = names.index(m.link)
            if isinstance(m, MarkerMount):
                items = [(m.marker_id, m.marker_length_m, m.T_link_marker.matrix)]
            else:
                if m.body.dictionary != canonical:
                    raise InputError(f"mounts[{k}]: body '{m.body.name}' uses dictionary {m.body.dictionary}, the arm {canonical}")
                items = [(mid, L, m.T_link_body.matrix @ T.matrix) for mid, (T, L) in m.body.markers.items()]
            for mid, L, T in items:
                if not 0 <= mid < size:
                    raise InputError(f"mounts[{k}]: marker id {mid} is not in dictionary {canonical} (0..{size - 1})")
                if mid in rows:
                    raise InputError(f"mounts[{k}]: marker id {mid} is mounted twice")
                rows[mid] = (li, L, np.array(T, dtype=np.float64))
        object.__setattr__(self, "mounts", mounts)
        n = self.chain.n_joints
        off = np.asarray(self.joint_zero_offsets, dtype=np.float64).reshape(-1)
        if off.size == 0:
            off = np.zeros(n)
        if off.shape != (n,):
            raise InputError(f"joint_zero_offsets must be {n} finite numbers, got shape {off.shape}")
        for i, (v, link) in enumerate(zip(off, self.chain.links)):
            try:
                check_number(LIMIT_CHECKS[link.joint_type], v)
            except ParameterError as exc:
                raise ParameterError(f"joint_zero_offsets[{i}]", exc.problem) from None
        off = off.copy()
        off.setflags(write=False)
        object.__setattr__(self, "joint_zero_offsets", off)
        unmarked = tuple(str(x) for x in self.allow_unmarked)
        for x in unmarked:
            if x not in names:
                raise InputError(f"allow_unmarked: link '{x}' is not in chain '{self.chain.name}'")
        object.__setattr__(self, "allow_unmarked", unmarked)
        ids = np.array(sorted(rows), dtype=np.int64)
        link_idx = np.array([rows[i][0] for i in ids], dtype=np.intp)
        lengths = np.array([rows[i][1] for i in ids], dtype=np.float64)
        Ts = np.array([rows[i][2] for i in ids], dtype=np.float64).reshape(-1, 4, 4)
        corners = np.array(
            [Ts[k, :3, :3] @ marker_object_points(lengths[k]).T + Ts[k, :3, 3:4] for k in range(len(ids))]
        ).reshape(-1, 3, 4).transpose(0, 2, 1)
        for key, arr in (("_ids", ids), ("_link_idx", link_idx), ("_lengths", lengths),
                         ("_T_link_marker", Ts), ("_corners", np.ascontiguousarray(corners))):
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ArmDescription):
            return NotImplemented
        return (
            self.chain == other.chain
            and self.dictionary == other.dictionary
            and self.mounts == other.mounts
            and np.array_equal(self.joint_zero_offsets, other.joint_zero_offsets)
            and self.allow_unmarked == other.allow_unmarked
        )

    __hash__ = object.__hash__

    # ----- queries -------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.chain.name

    @property
    def n_joints(self) -> int:
        return self.chain.n_joints

    @property
    def link_names(self) -> tuple[str, ...]:
        return self.chain.link_names

    @property
    def marker_ids(self) -> NDArray[np.int64]:
        """Every marker id on the arm (plain mounts and bodies), sorted, (M,)."""
        return self._ids

    @property
    def marker_link_indices(self) -> NDArray[np.intp]:
        """Link frame index (0 = base) of each marker in :attr:`marker_ids`, (M,)."""
        return self._link_idx

    @property
    def marker_corners_link(self) -> NDArray[np.float64]:
        """Corners of each marker in :attr:`marker_ids` in its link frame, (M, 4, 3) metres, TL TR BR BL."""
        return self._corners

    def marker_row(self, marker_id: int) -> int:
        """The row of ``marker_id`` in the arm's marker arrays (mounts in id order); :class:`InputError`
        for a marker the arm does not carry."""
        k = int(np.searchsorted(self._ids, int(marker_id)))
        if k >= len(self._ids) or self._ids[k] != int(marker_id):
            raise InputError(f"marker {marker_id} is not mounted on arm '{self.name}'")
        return k

    def has_marker(self, marker_id: int) -> bool:
        k = int(np.searchsorted(self._ids, int(marker_id)))
        return k < len(self._ids) and self._ids[k] == int(marker_id)

    def markers_on(self, link: str) -> tuple[int, ...]:
        """Ids of the markers (plain and on bodies) fixed to link ``link``, sorted."""
        li = self.chain.link_index(link)
        return tuple(int(i) for i in self._ids[self._link_idx == li])

    def link_of(self, marker_id: int) -> str:
        """Name of the link marker ``marker_id`` is fixed to; :class:`InputError` if not on the arm."""
        return self.link_names[self._link_idx[self.marker_row(marker_id)]]

    def marker_length_m(self, marker_id: int) -> float:
        return float(self._lengths[self.marker_row(marker_id)])

    def T_link_marker(self, marker_id: int) -> Transform:
        """Pose of marker ``marker_id`` in its link frame (``T_{link}_marker_{id}``)."""
        k = self.marker_row(marker_id)
        return Transform(self._T_link_marker[k], self.link_names[self._link_idx[k]], f"marker_{marker_id}")

    def marker_corners_in_link(self, marker_id: int) -> NDArray[np.float64]:
        """Corners (4, 3) of marker ``marker_id`` in its link frame, metres, TL, TR, BR, BL."""
        return self._corners[self.marker_row(marker_id)].copy()

    def unmarked_links(self) -> tuple[str, ...]:
        """Moving links (1..n) that carry no marker and are not listed in ``allow_unmarked``."""
        have = set(self._link_idx.tolist())
        return tuple(
            name for i, name in enumerate(self.link_names) if i > 0 and i not in have and name not in self.allow_unmarked
        )

    # ----- kinematics with the zero offsets ------------------------------------------------------
    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """``T_base_link_i`` (..., n + 1, 4, 4) at joint readings ``q`` (..., n) (zero offsets added)."""
        return self.chain.fk(np.asarray(q, dtype=np.float64) + self.joint_zero_offsets)

    def fk_end(self, q: ArrayLike) -> NDArray[np.float64]:
        """``T_base_end`` (..., 4, 4) at joint readings ``q`` (..., n)."""
        return self.chain.fk_end(np.asarray(q, dtype=np.float64) + self.joint_zero_offsets)

    def marker_corners_in_base(self, q: ArrayLike, ids: ArrayLike | None = None) -> NDArray[np.float64]:
        """Corners (..., M, 4, 3) in the base frame of markers ``ids`` (default all, sorted) at ``q`` (..., n)."""
        rows = slice(None) if ids is None else np.array([self.marker_row(int(i)) for i in np.ravel(ids)], dtype=np.intp)
        T = self.fk(q)[..., self._link_idx[rows], :, :]
        c = self._corners[rows]
        return np.einsum("...mij,mkj->...mki", T[..., :3, :3], c) + T[..., None, :3, 3]

    def replace(self, **changes: Any) -> ArmDescription:
        """A copy with some fields changed (``mounts``, ``joint_zero_offsets``, ``chain`` ...)."""
        return dataclasses.replace(self, **changes)


# The file format moved to arm_file; it is re-exported here so ``from robosight.robot.arm import load_arm``
# keeps working. Imported last: arm_file imports the types above from this module.
from robosight.robot.arm_file import (  # noqa: E402
    FORMAT,
    FORMAT_VERSION,
    arm_to_fields,
    load_arm,
    save_arm,
)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "ArmDescription",
    "BodyMount",
    "MarkerMount",
    "Mount",
    "arm_to_fields",
    "load_arm",
    "save_arm",
]
