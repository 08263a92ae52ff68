"""The renderer is exact: rendered geometry matches analytic projection through the camera model."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.geometry import Transform
from robosight.synth import Imaging, Placement, PlanarTarget, Renderer, demo_scene, marker_target

PINHOLE = CameraModel.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480)
DISTORTED = CameraModel.from_intrinsics(600.0, 610.0, 322.3, 236.8, 640, 480, [-0.08, 0.02, 0.0005, -0.0003, 0.0])

# (roll, pitch, yaw) of the target relative to "facing the camera", translation (m).
POSES = [
    ((0.0, 0.0, 0.0), (0.0013, 0.0021, 0.6)),  # frontal, edges axis-aligned at fractional pixels
    ((0.5, 0.3, 0.2), (0.03, -0.02, 0.55)),
    ((-0.6, 0.2, -0.3), (-0.05, 0.03, 0.7)),
    ((1.0, -0.2, 0.9), (0.08, 0.05, 0.8)),  # ~60 deg tilt
    ((0.0, 0.0, 0.35), (-0.11, -0.07, 0.5)),  # towards the image corner: strongest distortion
]


_RENDERERS: dict[int, Renderer] = {}


def _renderer(camera: CameraModel) -> Renderer:
    """One renderer per camera for the module (its ray table takes ~1 s to build)."""
    return _RENDERERS.setdefault(id(camera), Renderer(camera, 4))


def _pose(rpy, t) -> Transform:
    return Transform.from_rpy(np.pi + rpy[0], rpy[1], rpy[2], t)


def _white_card(w=0.1, h=0.07) -> PlanarTarget:
    return PlanarTarget("card", np.full((8, 8), 255, np.uint8), w, h)


def _polygon_area_centroid(uv):
    x, y = uv[:, 0], uv[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = cross.sum() / 2
    return abs(area), ((x + x1) * cross).sum() / (6 * area), ((y + y1) * cross).sum() / (6 * area)


@pytest.mark.parametrize("camera", [PINHOLE, DISTORTED], ids=["pinhole", "distorted"])
@pytest.mark.parametrize("rpy,t", POSES)
def test_rendered_area_and_centroid_match_the_analytic_projection(camera, rpy, t):
    card = _white_card()
    T = _pose(rpy, t)
    img = _renderer(camera).render([Placement(card, T)], background=0.0).image[:, :, 0] / 255.0
    # The analytic image of the card: its outline densely projected through the lens.
    area, cu, cv = _polygon_area_centroid(camera.project(T.apply(card.outline_m(4000))))
    v, u = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    mass = img.sum()
    assert mass == pytest.approx(area, rel=2e-3)
    assert abs((img * u).sum() / mass - cu) < 0.03
    assert abs((img * v).sum() / mass - cv) < 0.03


def _edge_line(img, p0, p1):
    """Fit the image of the straight edge p0->p1 of a white convex shape on black, from exact coverage
    sums across the edge (each column or row strip's white length locates the edge at its centre)."""
    d = p1 - p0
    pts = []
    horizontal = abs(d[0]) > abs(d[1])
    for s in np.linspace(0.25, 0.75, 25):
        q = p0 + s * d
        if horizontal:
            u = int(round(q[0]))
            vq = p0[1] + (u - p0[0]) * d[1] / d[0]
            v0, v1 = int(np.floor(vq)) - 4, int(np.floor(vq)) + 5
            strip = img[v0 : v1 + 1, u]
            first_inside = strip[0] > strip[-1]
            white = strip.sum()
            pts.append((u, v0 - 0.5 + white) if first_inside else (u, v1 + 0.5 - white))
        else:
            v = int(round(q[1]))
            uq = p0[0] + (v - p0[1]) * d[0] / d[1]
            u0, u1 = int(np.floor(uq)) - 4, int(np.floor(uq)) + 5
            strip = img[v, u0 : u1 + 1]
            first_inside = strip[0] > strip[-1]
            white = strip.sum()
            pts.append((u0 - 0.5 + white, v) if first_inside else (u1 + 0.5 - white, v))
    pts = np.array(pts, float)
    mean = pts.mean(0)
    _, _, vt = np.linalg.svd(pts - mean)
    normal = vt[1]
    return normal, normal @ mean


@pytest.mark.parametrize("rpy,t", POSES[1:])
def test_rendered_corners_agree_with_analytic_projection(rpy, t):
    """Corners measured from the image (intersections of fitted edges) vs the truth: < 0.05 px."""
    h = 0.05
    square = PlanarTarget("sq", np.full((4, 4), 255, np.uint8), 2 * h, 2 * h,
                          keypoints_m=np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]]))
    res = _renderer(PINHOLE).render([Placement(square, _pose(rpy, t))], background=0.0)
    img = res.image[:, :, 0] / 255.0
    truth = res.truth[0].keypoints_px
    lines = [_edge_line(img, truth[k], truth[(k + 1) % 4]) for k in range(4)]
    for k in range(4):
        (n1, c1), (n2, c2) = lines[k - 1], lines[k]
        corner = np.linalg.solve(np.array([n1, n2]), np.array([c1, c2]))
        assert np.linalg.norm(corner - truth[k]) < 0.05, (k, corner, truth[k])


def test_marker_texture_decodes_with_corners_in_opencv_order():
    """A rendered marker is read by plain OpenCV as the right ID, its first corner where the truth
    says the top-left corner is (so texture orientation and corner order are right)."""
    target = marker_target("6x6_250", 42, 0.05)
    T = Transform.from_rpy(np.pi + 0.3, 0.2, 0.7, (0.02, -0.01, 0.4))
    res = _renderer(PINHOLE).render([Placement(target, T)], background=128.0)
    d = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250))
    corners, ids, _ = d.detectMarkers(cv2.cvtColor(res.image, cv2.COLOR_BGR2GRAY))
    assert ids is not None and ids.ravel().tolist() == [42]
    assert np.abs(corners[0].reshape(4, 2) - res.truth[0].keypoints_px).max() < 1.0


def test_visible_fraction_measures_occlusion_by_a_nearer_card():
    far = _white_card(0.2, 0.2)
    near = _white_card(0.05, 0.2)
    # Frontal: the near card at half the depth, shifted so that it covers exactly the right half.
    T_far = _pose((0, 0, 0), (0.0, 0.0, 1.0))
    T_near = _pose((0, 0, 0), (0.025, 0.0, 0.5))
    res = _renderer(PINHOLE).render([Placement(far, T_far), Placement(near, T_near)], background=0.0)
    assert res.truth[0].visible_fraction == pytest.approx(0.5, abs=0.01)
    assert res.truth[1].visible_fraction == pytest.approx(1.0, abs=1e-6)


def test_truth_reports_distance_tilt_and_whether_corners_are_in_view():
    target = marker_target("6x6_250", 1, 0.05)
    tilt = np.radians(40.0)
    p = np.array([0.0, 0.0, 0.8])
    T = Transform.from_rpy(np.pi + tilt, 0.0, 0.0, p)
    inside = _renderer(PINHOLE).render([Placement(target, T)]).truth[0]
    assert inside.distance_m == pytest.approx(0.8)
    assert inside.tilt_rad == pytest.approx(tilt, abs=1e-9)
    assert inside.in_view
    edge = _renderer(PINHOLE).render([Placement(target, Transform.from_rpy(np.pi, 0, 0, (0.43, 0, 0.8)))]).truth[0]
    assert not edge.in_view


def test_noise_needs_an_explicit_generator_and_is_reproducible():
    scene = demo_scene(duration_s=0.2, fps=10)
    renderer = Renderer(scene.camera)
    placements = scene.placements(0.0)
    with pytest.raises(InputError):
        renderer.render(placements, imaging=Imaging(noise_sigma=2.0))
    a = renderer.render(placements, imaging=Imaging(noise_sigma=2.0), rng=np.random.default_rng(3)).image
    b = renderer.render(placements, imaging=Imaging(noise_sigma=2.0), rng=np.random.default_rng(3)).image
    c = renderer.render(placements, imaging=Imaging(noise_sigma=2.0), rng=np.random.default_rng(4)).image
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_demo_scene_spans_the_promised_distances_and_tilts():
    scene = demo_scene()
    dist, tilt = [], []
    for i in range(0, scene.n_frames, 3):
        for p in scene.placements(i / scene.fps):
            if p.target.marker_id is None:
                continue
            t = p.T_cam_target.translation
            dist.append(np.linalg.norm(t))
            tilt.append(np.degrees(np.arccos(-p.T_cam_target.rotation[:, 2] @ t / np.linalg.norm(t))))
    assert min(dist) < 0.33 and max(dist) > 1.95
    assert min(tilt) < 3 and 60 < max(tilt) <= 65.01
    assert len(scene.markers) >= 4
