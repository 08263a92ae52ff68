"""DH forward kinematics against independent computations: closed-form planar arms, the UR home pose,
per-link products written out here with SciPy rotations, product-of-exponentials, and (if installed)
Corke's Robotics Toolbox."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.robot import DHChain, DHLink, puma560, ur5e

TOL = 1e-9


# ----- independent reference kinematics -------------------------------------------------------------
def _rot(axis: str, angle: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler(axis, angle).as_matrix()
    return m


def _trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = [x, y, z]
    return m


def reference_fk(table, q, convention="standard", prismatic=()):
    """Frames 0..n by multiplying the four elementary transforms of each row, written independently."""
    frames = [np.eye(4)]
    for i, (a, alpha, d, off) in enumerate(table):
        theta = off if i in prismatic else q[i] + off
        dd = d + q[i] if i in prismatic else d
        if convention == "standard":
            A = _rot("z", theta) @ _trans(z=dd) @ _trans(x=a) @ _rot("x", alpha)
        else:
            A = _rot("x", alpha) @ _trans(x=a) @ _rot("z", theta) @ _trans(z=dd)
        frames.append(frames[-1] @ A)
    return np.array(frames)


def _hat(w, v):
    m = np.zeros((4, 4))
    m[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    m[:3, 3] = v
    return m


def poe_fk_end(table, q):
    """Product of exponentials: space screw axes of a standard-DH revolute arm taken at q = 0."""
    n = len(table)
    home = reference_fk(table, np.zeros(n))
    M = home[-1]
    out = np.eye(4)
    for i in range(n):
        w = home[i][:3, 2]  # joint i+1 turns about z of frame i (standard DH)
        p = home[i][:3, 3]
        out = out @ expm(_hat(w, -np.cross(w, p)) * q[i])
    return out @ M


def _table(chain: DHChain):
    return [(k.a, k.alpha, k.d, k.theta_offset) for k in chain.links]


# ----- closed form ---------------------------------------------------------------------------------
PLANAR_CASES = [(0.0, 0.0), (math.pi / 2, 0.0), (0.3, -1.1), (-2.5, 2.0), (math.pi, math.pi / 3)]


@pytest.mark.parametrize("q1,q2", PLANAR_CASES)
def test_planar_two_link_standard_matches_closed_form(q1, q2):
    l1, l2 = 0.3, 0.2
    chain = DHChain("planar", (DHLink("l1", l1, 0.0, 0.0), DHLink("l2", l2, 0.0, 0.0)), "standard")
    T = chain.fk([q1, q2])
    assert T.shape == (3, 4, 4)
    np.testing.assert_allclose(T[0], np.eye(4), atol=0)
    np.testing.assert_allclose(T[1][:3, 3], [l1 * math.cos(q1), l1 * math.sin(q1), 0], atol=TOL)
    end = [l1 * math.cos(q1) + l2 * math.cos(q1 + q2), l1 * math.sin(q1) + l2 * math.sin(q1 + q2), 0]
    np.testing.assert_allclose(T[2][:3, 3], end, atol=TOL)
    c, s = math.cos(q1 + q2), math.sin(q1 + q2)
    np.testing.assert_allclose(T[2][:3, :3], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=TOL)


@pytest.mark.parametrize("q1,q2", PLANAR_CASES)
def test_planar_two_link_modified_matches_closed_form(q1, q2):
    l1, l2 = 0.3, 0.2
    # Craig: row i holds (a_{i-1}, alpha_{i-1}); the second link's length comes in through the tool frame.
    chain = DHChain("planar", (DHLink("l1", 0.0, 0.0, 0.0), DHLink("l2", l1, 0.0, 0.0)), "modified",
                    T_last_end=Transform.from_rt(np.eye(3), [l2, 0, 0]))
    T = chain.fk([q1, q2])
    np.testing.assert_allclose(T[1][:3, 3], [0, 0, 0], atol=TOL)
    np.testing.assert_allclose(T[2][:3, 3], [l1 * math.cos(q1), l1 * math.sin(q1), 0], atol=TOL)
    end = [l1 * math.cos(q1) + l2 * math.cos(q1 + q2), l1 * math.sin(q1) + l2 * math.sin(q1 + q2), 0]
    np.testing.assert_allclose(chain.fk_end([q1, q2])[:3, 3], end, atol=TOL)


def test_prismatic_joint_slides_along_its_axis_from_the_row_offset():
    # A vertical slide (d = 0.1 + q) then a revolute arm of 0.25 m in the horizontal plane.
    chain = DHChain("rp", (DHLink("slide", 0.0, 0.0, 0.1, 0.0, "prismatic", 0.0, 0.5),
                           DHLink("arm", 0.25, 0.0, 0.0)), "standard")
    for z, th in [(0.0, 0.0), (0.2, 1.0), (0.45, -2.0)]:
        p = chain.fk_end([z, th])[:3, 3]
        np.testing.assert_allclose(p, [0.25 * math.cos(th), 0.25 * math.sin(th), 0.1 + z], atol=TOL)


def test_ur5e_home_pose_matches_the_published_closed_form():
    # At q = 0 a UR arm's flange sits at (a2 + a3, -(d4 + d6), d1 - d5) (UR's DH article).
    p = ur5e().chain.fk_end(np.zeros(6))[:3, 3]
    np.testing.assert_allclose(p, [-0.425 - 0.3922, -(0.1333 + 0.0996), 0.1625 - 0.0997], atol=TOL)


@pytest.mark.parametrize("build", [ur5e, puma560], ids=["ur5e", "puma560"])
def test_industrial_arms_match_per_link_products_and_product_of_exponentials(build):
    chain = build().chain
    rng = np.random.default_rng(7)
    Q = rng.uniform(chain.q_min, chain.q_max, size=(25, chain.n_joints))
    ours = chain.fk(Q)
    for q, T in zip(Q, ours):
        np.testing.assert_allclose(T, reference_fk(_table(chain), q), atol=TOL)
        np.testing.assert_allclose(T[-1], poe_fk_end(_table(chain), q), atol=TOL)


def test_against_robotics_toolbox_if_installed():
    rtb = pytest.importorskip("roboticstoolbox")
    rng = np.random.default_rng(3)
    Q = rng.uniform(-3, 3, size=(10, 6))
    puma = rtb.models.DH.Puma560()
    for q in Q:
        np.testing.assert_allclose(puma560().chain.fk_end(q), puma.fkine(q).A, atol=TOL)
    # rtb ships the classic UR5 (not the e-series): compare a chain built from the UR5 table.
    ur5 = rtb.models.DH.UR5()
    chain = DHChain("ur5", tuple(DHLink(f"l{i}", L.a, L.alpha, L.d, L.offset) for i, L in enumerate(ur5.links)),
                    "standard")
    for q in Q:
        np.testing.assert_allclose(chain.fk_end(q), ur5.fkine(q).A, atol=TOL)


# ----- conventions -----------------------------------------------------------------------------------
def _to_modified(chain: DHChain) -> DHChain:
    """The same physical arm in Craig's convention: (a, alpha) shift down one row; the last pair becomes
    the tool frame."""
    rows = chain.links
    links = []
    for i, k in enumerate(rows):
        a_prev, alpha_prev = (0.0, 0.0) if i == 0 else (rows[i - 1].a, rows[i - 1].alpha)
        links.append(DHLink(k.name, a_prev, alpha_prev, k.d, k.theta_offset, k.joint_type, k.q_min, k.q_max))
    last = rows[-1]
    tool = Transform(_trans(x=last.a) @ _rot("x", last.alpha))
    return DHChain(chain.name, tuple(links), "modified", T_last_end=tool)


@pytest.mark.parametrize("build", [ur5e, puma560], ids=["ur5e", "puma560"])
def test_standard_and_modified_descriptions_of_one_arm_agree(build):
    std = build().chain
    mod = _to_modified(std)
    rng = np.random.default_rng(11)
    Q = rng.uniform(-3, 3, size=(30, std.n_joints))
    np.testing.assert_allclose(mod.fk_end(Q), std.fk_end(Q), atol=TOL)
    # Each standard frame i is the modified frame i followed by Tx(a_i) Rx(alpha_i).
    Fs, Fm = std.fk(Q), mod.fk(Q)
    for i, k in enumerate(std.links):
        np.testing.assert_allclose(Fs[:, i + 1], Fm[:, i + 1] @ _trans(x=k.a) @ _rot("x", k.alpha), atol=TOL)
    # The joint axes are the same physical lines.
    (ps, ds), (pm, dm) = std.joint_axes(Q), mod.joint_axes(Q)
    np.testing.assert_allclose(ds, dm, atol=TOL)
    np.testing.assert_allclose(np.cross(ps - pm, ds), 0.0, atol=TOL)
    for q in Q[:5]:
        np.testing.assert_allclose(mod.fk(q), reference_fk(_table(mod), q, "modified"), atol=TOL)


def test_modified_convention_with_a_prismatic_joint_matches_the_reference():
    chain = DHChain("mixed", (DHLink("j1", 0.0, 0.0, 0.2), DHLink("j2", 0.1, -math.pi / 2, 0.05, 0.0, "prismatic", 0, 1),
                              DHLink("j3", 0.0, math.pi / 2, 0.0, 0.4)), "modified")
    rng = np.random.default_rng(2)
    for q in rng.uniform(0, 1, size=(10, 3)):
        np.testing.assert_allclose(chain.fk(q), reference_fk(_table(chain), q, "modified", prismatic=(1,)), atol=TOL)
    std = DHChain("mixed", chain.links, "standard")
    for q in rng.uniform(0, 1, size=(10, 3)):
        np.testing.assert_allclose(std.fk(q), reference_fk(_table(std), q, "standard", prismatic=(1,)), atol=TOL)


# ----- API shapes and checks -------------------------------------------------------------------------
def test_fk_is_vectorized_over_any_batch_shape():
    chain = ur5e().chain
    Q = np.random.default_rng(0).uniform(-3, 3, size=(4, 3, 6))
    T = chain.fk(Q)
    assert T.shape == (4, 3, 7, 4, 4)
    np.testing.assert_allclose(T[2, 1], chain.fk(Q[2, 1]), atol=0)
    assert chain.fk_end(Q).shape == (4, 3, 4, 4)
    assert chain.jacobian(Q).shape == (4, 3, 6, 6)


def test_jacobian_matches_finite_differences_of_the_end_pose():
    for chain in (ur5e().chain, _to_modified(puma560().chain)):
        q = np.random.default_rng(5).uniform(-2, 2, chain.n_joints)
        J = chain.jacobian(q)
        T0 = chain.fk_end(q)
        h = 1e-7
        for j in range(chain.n_joints):
            dq = np.zeros(chain.n_joints)
            dq[j] = h
            T1 = chain.fk_end(q + dq)
            v = (T1[:3, 3] - T0[:3, 3]) / h
            w = Rotation.from_matrix(T1[:3, :3] @ T0[:3, :3].T).as_rotvec() / h
            np.testing.assert_allclose(J[:3, j], v, atol=1e-6)
            np.testing.assert_allclose(J[3:, j], w, atol=1e-6)


def test_names_limits_and_clip():
    chain = puma560().chain
    assert chain.n_joints == 6
    assert chain.link_names == ("base", "link1", "link2", "link3", "link4", "link5", "link6")
    q = np.full(6, 10.0)
    np.testing.assert_allclose(chain.clip(q), chain.q_max)
    assert chain.link_index("link3") == 3


@pytest.mark.parametrize(
    "make",
    [
        lambda: DHLink("", 0, 0, 0),
        lambda: DHLink("base", 0, 0, 0),
        lambda: DHLink("x", float("nan"), 0, 0),
        lambda: DHLink("x", 0, 0, 0, joint_type="spherical"),  # type: ignore[arg-type]
        lambda: DHLink("x", 0, 0, 0, q_min=1.0, q_max=0.0),
        lambda: DHChain("c", (), "standard"),
        lambda: DHChain("c", (DHLink("x", 0, 0, 0), DHLink("x", 0, 0, 0)), "standard"),
        lambda: DHChain("c", (DHLink("x", 0, 0, 0),), "craig"),  # type: ignore[arg-type]
        lambda: ur5e().chain.fk(np.zeros(5)),
    ],
)
def test_bad_links_chains_and_joint_vectors_raise_input_error(make):
    with pytest.raises(InputError):
        make()


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"d": 1e300}, "d"),
        ({"d": float("inf")}, "d"),
        ({"a": -1e3}, "a"),
        ({"alpha": float("nan")}, "alpha"),
        ({"theta_offset": 1e300}, "theta_offset"),
        ({"a": "long"}, "a"),
        ({"a": True}, "a"),
        ({"q_max": 1e300}, "q_max"),
        ({"joint_type": "prismatic", "q_min": 0.0, "q_max": 1e3}, "q_max"),  # metres: at most 100
    ],
)
def test_dh_numbers_out_of_range_name_the_parameter(kwargs, field):
    from robosight.errors import ParameterError

    args = {"a": 0.1, "alpha": 0.0, "d": 0.2, **kwargs}
    with pytest.raises(ParameterError) as info:
        DHLink("elbow", **args)
    assert info.value.field == field and "elbow" in str(info.value)


def test_dh_numbers_in_range_are_kept_as_floats():
    link = DHLink("elbow", np.float32(0.5), 1, -0.25, theta_offset=np.int64(0), q_min=-2 * math.pi, q_max=2 * math.pi)
    assert (link.a, link.alpha, link.d, link.theta_offset) == (0.5, 1.0, -0.25, 0.0)
    assert all(type(getattr(link, k)) is float for k in ("a", "alpha", "d", "theta_offset", "q_min", "q_max"))
