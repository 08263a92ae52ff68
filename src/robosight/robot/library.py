"""Ready arm descriptions: a marker-tracked 4-DoF desktop arm and two published industrial DH tables.

Each function builds the :class:`~robosight.robot.arm.ArmDescription` in code; the same arms ship as
YAML files (``robosight/robot/data/<name>.yaml``, see :func:`data_path`) written by :func:`write_data_files`,
and a test checks the two agree.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.robot.arm import ArmDescription, MarkerMount, save_arm
from robosight.robot.dh import DHChain, DHLink

#: Names of the shipped arm files (``data_path(name)``).
ARM_NAMES: tuple[str, ...] = ("desktop_4dof", "ur5e", "puma560")

_PI = math.pi
_DEG = _PI / 180.0


def data_path(name: str) -> Path:
    """Path of the shipped arm file ``name`` (one of :data:`ARM_NAMES`); :class:`InputError` otherwise."""
    if name not in ARM_NAMES:
        raise InputError(f"no shipped arm '{name}' (available: {', '.join(ARM_NAMES)})")
    return Path(str(resources.files("robosight.robot") / "data" / f"{name}.yaml"))


def _mount(link: str, marker_id: int, xyz: tuple[float, float, float], rpy_deg: tuple[float, float, float],
           length_m: float = 0.05) -> MarkerMount:
    r, p, y = (v * _DEG for v in rpy_deg)
    return MarkerMount(link, marker_id, length_m, Transform.from_rpy(r, p, y, xyz, link, f"marker_{marker_id}"))


# Orientations of a marker (its z = the face normal) on a face of a box, in the box frame.
_FACE_PZ = (0.0, 0.0, 0.0)       # normal +z, marker x = +x
_FACE_NZ = (180.0, 0.0, 0.0)     # normal -z
_FACE_PY = (-90.0, 0.0, 0.0)     # normal +y, marker x = +x
_FACE_NY = (90.0, 0.0, 0.0)      # normal -y, marker x = +x, marker y = +z
_FACE_PX = (0.0, 90.0, 0.0)      # normal +x, marker y = +y


def desktop_4dof() -> ArmDescription:
    """A hobby-servo desktop arm (base yaw, shoulder, elbow and wrist pitch), standard DH, 16 markers.

    Frames (standard DH): the base frame has z up, its origin on the top of the base plate. At q = 0 the
    upper arm points straight up and the forearm and hand point forward (+x of the base). Links:
    turret (shoulder 0.10 m above the plate), upper arm 0.14 m, forearm 0.12 m, hand 0.06 m.

    Markers (``6x6_250``, 5 cm, ids 0..15): four on the base (two on the plate top, one on the front face,
    one on the right side, -y), three on the turret (both sides and front) and three on each of the
    upper arm, forearm and hand (both side faces, normals along the pitch axes, and the top face).
    """
    links = (
        DHLink("turret", a=0.0, alpha=_PI / 2, d=0.10, theta_offset=0.0, q_min=-150 * _DEG, q_max=150 * _DEG),
        DHLink("upper_arm", a=0.14, alpha=0.0, d=0.0, theta_offset=_PI / 2, q_min=-100 * _DEG, q_max=100 * _DEG),
        DHLink("forearm", a=0.12, alpha=0.0, d=0.0, theta_offset=-_PI / 2, q_min=-120 * _DEG, q_max=120 * _DEG),
        DHLink("hand", a=0.06, alpha=0.0, d=0.0, theta_offset=0.0, q_min=-100 * _DEG, q_max=100 * _DEG),
    )
    chain = DHChain("desktop_4dof", links, "standard")
    mounts = [
        # Base plate (0.22 x 0.22 x 0.06 m box below the base origin).
        _mount("base", 0, (0.06, 0.07, 0.0), _FACE_PZ),
        _mount("base", 1, (0.06, -0.07, 0.0), _FACE_PZ),
        _mount("base", 2, (0.11, 0.0, -0.03), _FACE_PX),
        _mount("base", 3, (0.0, -0.11, -0.03), _FACE_NY),
        # Turret: frame 1 is at the shoulder, y1 up, z1 along the shoulder axis; column 7 cm wide.
        _mount("turret", 4, (0.0, -0.05, 0.035), _FACE_PZ),
        _mount("turret", 5, (0.0, -0.05, -0.035), _FACE_NZ),
        _mount("turret", 6, (0.035, -0.05, 0.0), _FACE_PX),
    ]
    # Pitch links: frame i at the far end of link i, x_i along the link, z_i along the pitch axes.
    next_id = 7
    for name, length, half_width in (("upper_arm", 0.14, 0.03), ("forearm", 0.12, 0.03), ("hand", 0.06, 0.03)):
        mid = -length / 2
        mounts += [
            _mount(name, next_id, (mid, 0.0, half_width), _FACE_PZ),
            _mount(name, next_id + 1, (mid, 0.0, -half_width), _FACE_NZ),
            _mount(name, next_id + 2, (mid, half_width, 0.0), _FACE_PY),
        ]
        next_id += 3
    return ArmDescription(chain, "6x6_250", tuple(mounts))


def ur5e() -> ArmDescription:
    """Universal Robots UR5e, standard DH, two 6 cm markers per moving link and two on the base.

    DH table: Universal Robots, "DH parameters for calculations of kinematics and dynamics"
    (universal-robots.com/articles/ur/application-installation/dh-parameters-for-calculations-of-kinematics-and-dynamics/):
    UR5e a = [0, -0.425, -0.3922, 0, 0, 0] m, d = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996] m,
    alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]. Joint ranges +-360 degrees (UR5e user manual).
    The marker mounts are illustrative (for synthetic tests and demos), not a UR accessory.
    """
    a = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
    d = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
    alpha = (_PI / 2, 0.0, 0.0, _PI / 2, -_PI / 2, 0.0)
    names = ("shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3")
    links = tuple(DHLink(n, a[i], alpha[i], d[i], 0.0, "revolute", -2 * _PI, 2 * _PI) for i, n in enumerate(names))
    chain = DHChain("ur5e", links, "standard")
    L = 0.06
    mounts = [
        _mount("base", 0, (0.10, 0.0, 0.02), _FACE_PX, L),
        _mount("base", 1, (0.0, -0.10, 0.02), _FACE_NY, L),
        # Shoulder: frame 1 at the shoulder axis (z1 horizontal, y1 up).
        _mount("shoulder", 2, (0.0, -0.06, 0.07), _FACE_PZ, L),
        _mount("shoulder", 3, (0.07, -0.06, 0.0), _FACE_PX, L),
        # Upper arm / forearm: frame i at the elbow / wrist; the link runs along +x_i back to joint i.
        _mount("upper_arm", 4, (0.2125, 0.0, 0.14), _FACE_PZ, L),
        _mount("upper_arm", 5, (0.2125, 0.06, 0.07), _FACE_PY, L),
        _mount("forearm", 6, (0.1961, 0.0, 0.06), _FACE_PZ, L),
        _mount("forearm", 7, (0.1961, 0.05, 0.0), _FACE_PY, L),
        # Wrists: small housings around each frame origin.
        _mount("wrist_1", 8, (0.0, 0.0, 0.05), _FACE_PZ, L),
        _mount("wrist_1", 9, (0.05, 0.0, 0.0), _FACE_PX, L),
        _mount("wrist_2", 10, (0.0, 0.0, 0.05), _FACE_PZ, L),
        _mount("wrist_2", 11, (0.05, 0.0, 0.0), _FACE_PX, L),
        _mount("wrist_3", 12, (0.04, 0.0, 0.0), _FACE_PX, L),
        _mount("wrist_3", 13, (0.0, 0.04, 0.0), _FACE_PY, L),
    ]
    return ArmDescription(chain, "6x6_250", tuple(mounts))


def puma560() -> ArmDescription:
    """Unimation Puma 560, standard DH, no markers (``allow_unmarked`` lists every link).

    DH table and limits: P. Corke, Robotics Toolbox for Python, ``roboticstoolbox/models/DH/Puma560.py``
    (kinematics from Corke & Armstrong-Helouvry, "A search for consensus among model parameters reported
    for the PUMA 560 robot", ICRA 1994; limits from Wang & Chen 1991): a = [0, 0.4318, 0.0203, 0, 0, 0] m,
    d = [0.67183, 0, 0.15005, 0.4318, 0, 0] m, alpha = [pi/2, 0, -pi/2, pi/2, -pi/2, 0]. As in that model
    (unlike the MATLAB toolbox's), d1 includes the 26.45 inch pedestal.
    """
    a = (0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0)
    d = (26.45 * 0.0254, 0.0, 0.15005, 0.4318, 0.0, 0.0)  # pedestal + shoulder: 0.67183 m
    alpha = (_PI / 2, 0.0, -_PI / 2, _PI / 2, -_PI / 2, 0.0)
    lim_deg = ((-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266))
    links = tuple(
        DHLink(f"link{i + 1}", a[i], alpha[i], d[i], 0.0, "revolute", lim_deg[i][0] * _DEG, lim_deg[i][1] * _DEG)
        for i in range(6)
    )
    chain = DHChain("puma560", links, "standard")
    return ArmDescription(chain, "6x6_250", (), allow_unmarked=tuple(k.name for k in links))


def write_data_files(folder: str | Path) -> list[Path]:
    """Write every shipped arm as ``folder/<name>.yaml`` (how ``robot/data`` is regenerated)."""
    out = []
    for name, build in (("desktop_4dof", desktop_4dof), ("ur5e", ur5e), ("puma560", puma560)):
        out.append(save_arm(build(), Path(folder) / f"{name}.yaml",
                            header=f"Generated by robosight.robot.library.write_data_files ({name}()).\n"
                                   "See that function's docstring for the source of the DH table."))
    return out
