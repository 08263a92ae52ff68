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


# ---- linear motion blur -------------------------------------------------------------------------------


def _frontal_square(half_m: float, t) -> tuple[PlanarTarget, Transform]:
    h = half_m
    square = PlanarTarget("sq", np.full((4, 4), 255, np.uint8), 2 * h, 2 * h,
                          keypoints_m=np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]]))
    return square, _pose((0.0, 0.0, 0.0), t)


def _half_crossing(profile: np.ndarray, rising: bool) -> float:
    """Sub-pixel index where a monotonic edge profile crosses 0.5 (linear interpolation)."""
    p = profile if rising else profile[::-1]
    i = int(np.argmax(p >= 0.5))
    x = i - 1 + (0.5 - p[i - 1]) / (p[i] - p[i - 1])
    return x if rising else len(profile) - 1 - x


@pytest.mark.parametrize("angle", [0.6, 1.0, 2.3, -0.8])
def test_motion_blur_keeps_every_edge_half_crossing_at_the_analytic_truth(angle):
    """A 7 px streak at an oblique angle spreads every edge of a frontal square over 4-6 px but, being
    symmetric about 0, moves no edge's 50 % crossing away from the analytic projection (the pose at
    mid-exposure). Oblique only: a sharp, area-sampled edge has no linear profile to interpolate."""
    square, T = _frontal_square(0.08, (0.0113, -0.0071, 0.6))  # ~160 px, edges at fractional pixels
    res = _renderer(PINHOLE).render([Placement(square, T)], background=0.0,
                                    imaging=Imaging(motion_blur_px=7.0, motion_blur_angle_rad=angle))
    img = res.image[:, :, 0] / 255.0
    k = res.truth[0].keypoints_px  # TL, TR, BR, BL; frontal with the image axes
    left, right = k[[0, 3], 0].mean(), k[[1, 2], 0].mean()
    top, bottom = k[[0, 1], 1].mean(), k[[2, 3], 1].mean()
    rows = np.arange(int(top) + 20, int(bottom) - 20)
    cols = np.arange(int(left) + 20, int(right) - 20)
    mid_u, mid_v = int((left + right) / 2), int((top + bottom) / 2)
    found = {
        "left": np.mean([_half_crossing(img[r, :mid_u], True) for r in rows]),
        "right": np.mean([mid_u + _half_crossing(img[r, mid_u:], False) for r in rows]),
        "top": np.mean([_half_crossing(img[:mid_v, c], True) for c in cols]),
        "bottom": np.mean([mid_v + _half_crossing(img[mid_v:, c], False) for c in cols]),
    }
    for name, truth in (("left", left), ("right", right), ("top", top), ("bottom", bottom)):
        assert abs(found[name] - truth) <= 0.05, (name, found[name], truth)


@pytest.mark.parametrize("angle", [0.0, 0.6, np.pi / 2, 2.3])
@pytest.mark.parametrize("rpy,t", [((0.0, 0.0, 0.0), (0.0113, -0.0071, 0.6)), POSES[3]])
def test_motion_blur_keeps_the_intensity_centroid_at_the_analytic_truth(angle, rpy, t):
    """Frontal and ~60 deg tilted squares under a 7 px streak: the light is conserved and its centroid
    is the centroid of the analytically projected outline, to <= 0.05 px."""
    square, _ = _frontal_square(0.05, t)
    T = _pose(rpy, t)
    img = _renderer(PINHOLE).render([Placement(square, T)], background=0.0,
                                    imaging=Imaging(motion_blur_px=7.0, motion_blur_angle_rad=angle)).image
    img = img[:, :, 0] / 255.0
    area, cu, cv = _polygon_area_centroid(PINHOLE.project(T.apply(square.outline_m(1000))))
    v, u = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    mass = img.sum()
    assert mass == pytest.approx(area, rel=2e-3)
    assert abs((img * u).sum() / mass - cu) <= 0.05
    assert abs((img * v).sum() / mass - cv) <= 0.05


def _width_10_90(profile: np.ndarray) -> float:
    """10-90 % rise distance (px) of a rising edge profile going from 0 to 1."""
    def cross(level):
        i = int(np.argmax(profile >= level))
        return i - 1 + (level - profile[i - 1]) / (profile[i] - profile[i - 1])

    return cross(0.9) - cross(0.1)


@pytest.mark.parametrize("length", [3.0, 5.0, 7.0, 9.0])
def test_motion_blur_of_length_L_spreads_an_edge_across_the_streak_over_L_pixels(length):
    """A box streak of length L turns a step across it into a linear ramp L px long (10-90 % rise =
    0.8 L), while an edge along the streak stays sharp."""
    square, T = _frontal_square(0.08, (0.0113, -0.0071, 0.6))
    img = _renderer(PINHOLE).render([Placement(square, T)], background=0.0,
                                    imaging=Imaging(motion_blur_px=length)).image[:, :, 0] / 255.0
    sharp = _renderer(PINHOLE).render([Placement(square, T)], background=0.0).image[:, :, 0] / 255.0
    r, c = 240, 330  # inside the square, away from its corners
    across = np.mean([_width_10_90(img[rr, : c]) for rr in range(r - 10, r + 10)])
    along = np.mean([_width_10_90(img[: r, cc]) for cc in range(c - 10, c + 10)])
    along_sharp = np.mean([_width_10_90(sharp[: r, cc]) for cc in range(c - 10, c + 10)])
    # An ideal box ramp L long rises 10-90 % over 0.8 L; the pixel footprint and the kernel's linear
    # interpolation add a fixed ~1/4-1/2 px, which matters only for short streaks.
    assert 0.8 * length - 0.05 <= across <= 0.8 * length + (0.6 if length < 4 else 0.25)
    assert along == pytest.approx(along_sharp, abs=0.05)  # untouched: the streak runs along it


def test_motion_blur_kernel_is_normalised_centred_and_symmetric():
    from robosight.synth.render import motion_blur_kernel

    for length, angle in ((0.0, 0.0), (0.4, 1.0), (3.0, 0.3), (7.0, 2.0), (8.5, -0.7)):
        k = motion_blur_kernel(length, angle).astype(np.float64)
        assert k.shape[0] == k.shape[1] and k.shape[0] % 2 == 1
        assert k.sum() == pytest.approx(1.0, abs=1e-6)
        assert np.array_equal(k, k[::-1, ::-1])
        c = k.shape[0] // 2
        v, u = np.mgrid[0 : k.shape[0], 0 : k.shape[1]] - c
        # Second moment along the streak = L^2 / 12 (box) + 1/6 (linear interpolation), none across it.
        d = np.array([np.cos(angle), np.sin(angle)])
        along = ((u * d[0] + v * d[1]) ** 2 * k).sum()
        assert along == pytest.approx(length**2 / 12, abs=0.2)
    with pytest.raises(InputError):
        Imaging(motion_blur_px=-1.0)
