"""Overlays on BGR images: marker outlines and IDs, pose axes, distances, detections, tracks and trails,
the projected arm skeleton and joint angles, frame info."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera import CameraModel
from robosight.errors import InputError
from robosight.frames import Frame, Result
from robosight.geometry import Transform
from robosight.markers.stage import poses_by_row

if TYPE_CHECKING:
    from robosight.detect.detections import Detections

_GREEN = (60, 220, 60)
_RED = (40, 40, 230)
_BLUE = (230, 120, 30)
_YELLOW = (0, 220, 255)
_WHITE = (255, 255, 255)


def _text(img: NDArray, text: str, org: tuple[int, int], color=_WHITE, scale: float = 0.45) -> None:
    """Text on a dark box (an outline drawn thicker would be wider: OpenCV's advance grows with it)."""
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = org
    x0, y0, x1, y1 = max(x - 2, 0), max(y - h - 3, 0), min(x + w + 2, img.shape[1] - 1), min(y + base + 1, img.shape[0] - 1)
    if x1 > x0 and y1 > y0:
        img[y0:y1, x0:x1] = (img[y0:y1, x0:x1] * 0.35).astype(img.dtype)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)


def _label_origin(quad: NDArray, text: str, shape: tuple[int, ...], scale: float = 0.45) -> tuple[int, int]:
    """Where a label of ``quad`` goes: centred above it, or below it when there is no room above."""
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    top, bottom = float(quad[:, 1].min()), float(quad[:, 1].max())
    u = int(round(float(quad[:, 0].mean()) - w / 2))
    v = int(top) - 6 if top > 30 else int(bottom) + h + 8
    return min(max(u, 2), max(shape[1] - w - 4, 2)), v


def draw_marker_outlines(img: NDArray, corners: NDArray, ids: NDArray) -> None:
    """Draw each (4, 2) quad of ``corners`` (one per row, ``ids`` (N,) their marker ids) with its first
    corner marked, in place. Labels: :func:`draw_marker_labels`."""
    for quad in corners:
        pts = np.round(quad * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [pts], True, _GREEN, 1, cv2.LINE_AA, shift=4)
        c0 = tuple(np.round(quad[0]).astype(int))
        cv2.circle(img, c0, 3, _RED, -1, cv2.LINE_AA)


def draw_marker_labels(img: NDArray, corners: NDArray, labels: list[str]) -> None:
    """Draw ``labels[k]`` next to quad ``corners[k]`` (centred above it, below when there is no room),
    in place: each row gets its own label, so two quads of one id get two."""
    if len(labels) != len(corners):
        raise InputError(f"{len(corners)} quads but {len(labels)} labels")
    for quad, text in zip(corners, labels):
        if text:
            _text(img, text, _label_origin(np.asarray(quad), text, img.shape), _YELLOW)


def draw_axes(img: NDArray, camera: CameraModel, T_cam_obj: Transform, length_m: float) -> None:
    """Draw the x (red), y (green), z (blue) axes of frame ``obj`` through the camera, in place."""
    pts = T_cam_obj.apply(np.array([[0, 0, 0], [length_m, 0, 0], [0, length_m, 0], [0, 0, length_m]], float))
    if np.any(pts[:, 2] <= 1e-3):
        return
    uv = camera.project(pts)
    if not np.all(np.isfinite(uv)) or np.abs(uv).max() > 1e5:
        return
    o = np.round(uv[0] * 16).astype(int)
    for k, color in ((1, _RED), (2, _GREEN), (3, _BLUE)):
        cv2.line(img, tuple(o), tuple(np.round(uv[k] * 16).astype(int)), color, 2, cv2.LINE_AA, shift=4)


def marker_labels(result: Result) -> list[str]:
    """One label per row of ``result.markers``: ``id N``, then the distance (mm) when a pose was solved
    from that row, and ``?`` when that pose is ambiguous."""
    rows = result.markers
    if rows is None:
        return []
    by_row = poses_by_row(rows, result.marker_poses)
    labels = []
    for k, mid in enumerate(rows.ids.tolist()):
        p = by_row.get(k)
        text = f"id {mid}"
        if p is not None:
            text += f"  {p.distance_m * 1000:.0f} mm" + (" ?" if p.ambiguous else "")
        labels.append(text)
    return labels


def annotate_markers(frame: Frame, result: Result, marker_length_m: float | None = None) -> NDArray[np.uint8]:
    """A copy of the frame with every detected marker's outline and label (id, distance in mm when its
    pose was solved, ``?`` when that pose is ambiguous) at its own quad, pose axes (when the frame has a
    camera), body poses, and the frame time and marker count."""
    if frame.image is None:
        raise InputError("cannot annotate a frame without an image")
    img = frame.image.copy()
    camera = frame.camera
    n = 0
    rows = result.markers
    if rows is not None and len(rows):
        n = len(rows)
        draw_marker_outlines(img, rows.corners, rows.ids)
    if camera is not None:
        for p in result.marker_poses:
            draw_axes(img, camera, p.T_cam_marker, 0.6 * (marker_length_m or 0.05))
    if rows is not None and len(rows):
        draw_marker_labels(img, rows.corners, marker_labels(result))
    for k, b in enumerate(result.body_poses):
        if camera is not None:
            draw_axes(img, camera, b.T_cam_body, 1.5 * (marker_length_m or 0.05))
        _text(img, f"{b.body_name}: {1000 * b.distance_m:.0f} mm, {b.reprojection_error_px:.2f} px, "
              f"{len(b.inlier_ids)} markers", (8, 38 + 18 * k), _YELLOW)
    _text(img, f"t {frame.t:6.2f} s  frame {frame.index}  markers {n}", (8, 18))
    return img


def _class_colour(class_id: int) -> tuple[int, int, int]:
    """A stable, distinct BGR colour per class (golden-ratio hue steps)."""
    hue = int((class_id * 0.618033988749895 % 1.0) * 179)
    bgr = cv2.cvtColor(np.array([[[hue, 200, 255]]], np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
    return int(bgr[0]), int(bgr[1]), int(bgr[2])


def annotate_detections(frame: Frame, result: Result) -> NDArray[np.uint8]:
    """A copy of the frame with each detection's box, mask (tinted), class, score, track id and 3-D
    position (metres, camera frame) when known."""
    if frame.image is None:
        raise InputError("cannot annotate a frame without an image")
    img = frame.image.copy()
    det = result.detections
    if det is None or len(det) == 0:
        return img
    names = det.names
    pos = det.data.get("position_cam")
    if det.mask is not None and det.mask.shape[1:] == img.shape[:2]:
        for i in range(len(det)):
            tint = np.array(_class_colour(int(det.class_id[i])), np.float32)
            m = det.mask[i]
            img[m] = (img[m] * 0.55 + tint * 0.45).astype(np.uint8)
    for i in range(len(det)):
        colour = _class_colour(int(det.class_id[i]))
        x1, y1, x2, y2 = (int(round(float(v))) for v in det.xyxy[i])
        cv2.rectangle(img, (x1, y1), (max(x2 - 1, x1), max(y2 - 1, y1)), colour, 2, cv2.LINE_AA)
        label = f"{names[i]} {float(det.confidence[i]):.2f}"
        if det.tracker_id is not None:
            label = f"#{int(det.tracker_id[i])} " + label
        if pos is not None and np.all(np.isfinite(pos[i])):
            x, y, z = (float(v) for v in pos[i])
            label += f" ({x:+.2f},{y:+.2f},{z:.2f}) m"
        _text(img, label, (x1 + 2, max(y1 - 4, 12)), colour)
    return img


def draw_tracks(
    img: NDArray[np.uint8],
    detections: Detections,
    trails: dict[int, list[tuple[float, float]]],
) -> NDArray[np.uint8]:
    """Draw tracked boxes with their ``#id`` and each track's trail into ``img`` (in place; also returned).

    ``detections`` needs ``tracker_id`` (rows without one, or with an id < 0, are drawn without a trail);
    ``trails`` maps a track id to its recent box centres ``(x, y)`` in image pixels, oldest first (the
    caller keeps it, e.g. a bounded deque per id). Colours are stable per track id."""
    for tid, pts in trails.items():
        if len(pts) < 2:
            continue
        colour = _class_colour(int(tid))
        poly = np.round(np.asarray(pts, np.float64) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [poly], False, colour, 2, cv2.LINE_AA, shift=4)
    ids = detections.tracker_id
    names = detections.names
    for i in range(len(detections)):
        tid = int(ids[i]) if ids is not None else -1
        colour = _class_colour(tid) if tid >= 0 else _WHITE
        x1, y1, x2, y2 = (int(round(float(v))) for v in detections.xyxy[i])
        cv2.rectangle(img, (x1, y1), (max(x2 - 1, x1), max(y2 - 1, y1)), colour, 2, cv2.LINE_AA)
        label = (f"#{tid} " if tid >= 0 else "") + f"{names[i]} {float(detections.confidence[i]):.2f}"
        _text(img, label, (x1 + 2, max(y1 - 4, 12)), colour)
    return img


def annotate_arm(frame: Frame, result: Result, axis_length_m: float = 0.05) -> NDArray[np.uint8]:
    """A copy of the frame with the arm's markers, its skeleton (joint origins projected through the
    camera at the estimated ``T_cam_base``), the base and end-effector axes and each joint angle (degrees;
    ``?`` for a joint this frame's markers do not constrain), from ``result.arm`` (an
    :class:`~robosight.apps.arm.ArmFrameResult`, read by attribute; ``None`` = no arm markers seen)."""
    if frame.image is None:
        raise InputError("cannot annotate a frame without an image")
    img = frame.image.copy()
    if result.markers is not None and len(result.markers):
        draw_marker_outlines(img, result.markers.corners, result.markers.ids)
    arm = result.arm
    camera = frame.camera
    if arm is None:
        _text(img, f"t {frame.t:6.2f} s  frame {frame.index}  no arm markers", (8, 18), _RED)
        return img
    if camera is not None and arm.T_cam_base is not None and arm.T_base_links is not None:
        T = arm.T_cam_base.matrix @ np.asarray(arm.T_base_links)
        pts = T[:, :3, 3]
        if np.all(pts[:, 2] > 1e-3):
            if arm.T_cam_end is not None:
                pts = np.vstack([pts, arm.T_cam_end.translation[None]])
            uv = camera.project(pts)
            if np.all(np.isfinite(uv)) and np.abs(uv).max() < 1e5:
                p16 = np.round(uv * 16).astype(np.int32)
                cv2.polylines(img, [p16.reshape(-1, 1, 2)], False, _YELLOW, 2, cv2.LINE_AA, shift=4)
                for k, p in enumerate(p16):
                    cv2.circle(img, (int(p[0]), int(p[1])), 4 * 16, _WHITE, 1, cv2.LINE_AA, shift=4)
                    if 1 <= k <= len(arm.q):
                        j = k - 1
                        val = "?" if not bool(arm.observable[j]) else f"{np.degrees(arm.q[j]):+.1f}"
                        _text(img, f"q{k} {val}", (int(uv[k - 1, 0]) + 8, int(uv[k - 1, 1]) + 4), _YELLOW, 0.4)
        draw_axes(img, camera, arm.T_cam_base, 2 * axis_length_m)
        if arm.T_cam_end is not None:
            draw_axes(img, camera, arm.T_cam_end, axis_length_m)
    rms = f"{arm.rms_px:.2f} px" if np.isfinite(arm.rms_px) else "–"
    q_txt = "  ".join("?" if not np.isfinite(x) else f"{np.degrees(x):+.1f}" for x in arm.q)
    _text(img, f"t {frame.t:6.2f} s  frame {frame.index}  {arm.method}: {arm.n_markers} markers, rms {rms}", (8, 18))
    _text(img, f"q (deg): {q_txt}", (8, 38), _YELLOW)
    return img
