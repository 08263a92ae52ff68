"""The arm's body for the renderer: each link a box of flat cards (:class:`LinkBox`, link frame), a marker
mounted on a face drawn as a printed sticker with grey filler cards tiled around it (so no two cards of a
face overlap and the far-to-near order never paints the body over its own marker)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.markers.dictionary import get_dictionary
from robosight.robot.arm import ArmDescription
from robosight.synth.targets import INK_LEVEL, PAPER_LEVEL, PlanarTarget, flat_target

#: White border printed around each marker, in marker cells (the faces of the desktop arm are 6 cm wide).
STICKER_QUIET_ZONE_CELLS = 0.5


@dataclass(frozen=True)
class LinkBox:
    """An axis-aligned box ``lo``..``hi`` (metres, each (3,)) in the frame of link ``link``, grey ``level``."""

    link: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    level: int = 160


def desktop_4dof_boxes() -> tuple[LinkBox, ...]:
    """Bodies of :func:`~robosight.robot.library.desktop_4dof`: a 22 x 22 x 6 cm base plate, a 7 cm
    turret column, and 6 x 6 cm pitch links shortened at the joints so that neighbours do not intersect."""
    return (
        LinkBox("base", (-0.11, -0.11, -0.06), (0.11, 0.11, 0.0), level=95),
        # Turret frame: x forward, y up (shoulder at y = 0, plate at y = -0.10), z along the shoulder axis.
        LinkBox("turret", (-0.035, -0.10, -0.035), (0.035, -0.006, 0.035), level=150),
        # Pitch links: frame i at the far end, the link along -x_i.
        LinkBox("upper_arm", (-0.106, -0.03, -0.03), (-0.034, 0.03, 0.03), level=170),
        LinkBox("forearm", (-0.096, -0.03, -0.03), (-0.024, 0.03, 0.03), level=170),
        LinkBox("hand", (-0.059, -0.03, -0.03), (0.0, 0.03, 0.03), level=185),
    )


def marker_bounding_boxes(arm: ArmDescription, pad_m: float = 0.005) -> tuple[LinkBox, ...]:
    """Fallback bodies for any arm: per link, the bounding box of its marker corners padded by ``pad_m``
    (markers then lie on a face only where the box happens to be flat there)."""
    out = []
    for li, name in enumerate(arm.link_names):
        ids = arm.markers_on(name)
        if not ids:
            continue
        pts = np.concatenate([arm.marker_corners_in_link(i) for i in ids])
        lo, hi = pts.min(axis=0) - pad_m, pts.max(axis=0) + pad_m
        out.append(LinkBox(name, tuple(lo.tolist()), tuple(hi.tolist()), 150 + 5 * (li % 4)))  # type: ignore[arg-type]
    return tuple(out)


@dataclass(frozen=True)
class Card:
    """A card fixed to a link: its target, ``T_link_card`` (4, 4) and the marker ids printed on it."""

    link_index: int
    target: PlanarTarget
    T_link_card: NDArray[np.float64]
    marker_ids: tuple[int, ...] = ()


def _overlap(edges: NDArray[np.floating], cells: NDArray[np.floating]) -> NDArray[np.float64]:
    """(len(edges)-1, len(cells)-1) overlap lengths of texel intervals with cell intervals, both increasing."""
    lo = np.maximum(edges[:-1, None], cells[None, :-1])
    hi = np.minimum(edges[1:, None], cells[None, 1:])
    return np.clip(hi - lo, 0.0, None).astype(np.float64)


def _axis_aligned(T: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.int64] | None:
    """The marker's x and y axes in face (u, v) components, (2, 2) integers, if they lie along u / v."""
    m = np.array([[T[:3, 0] @ u, T[:3, 0] @ v], [T[:3, 1] @ u, T[:3, 1] @ v]])
    r = np.rint(m)
    return r.astype(np.int64) if np.allclose(m, r, atol=1e-6) and abs(round(np.linalg.det(r))) == 1 else None


def _baked_face(arm: ArmDescription, link_index: int, name: str, level: int, R: NDArray[np.float64],
                c: NDArray[np.float64], W: float, H: float, markers: list[tuple[int, NDArray[np.int64], float, float]],
                seed: int) -> Card:
    """One card covering a W x H face (frame R = [u v n] at centre c) with ``markers`` printed on it.

    Texels are a 16th of a marker cell; the card is shifted by under half a texel so that the first marker's
    edges fall on texel edges; any other marker is rasterised by exact area coverage (its edges then sit
    within ~0.02 px of the truth after the renderer's bilinear sampling)."""
    d = get_dictionary(arm.dictionary)
    n_cells = d.markerSize + 2
    s = min(arm.marker_length_m(m[0]) for m in markers) / (n_cells * 16)
    tw, th = max(1, int(round(W / s))), max(1, int(round(H / s)))
    # Card left edge U0 and top edge V1 in face coordinates, snapped to the first marker.
    mid0, _, mu0, mv0 = markers[0]
    h0 = 0.5 * arm.marker_length_m(mid0)
    U0 = (mu0 - h0) - s * round(((mu0 - h0) + W / 2) / s)
    V1 = (mv0 + h0) + s * round((H / 2 - (mv0 + h0)) / s)
    eu = U0 + s * np.arange(tw + 1)
    ew = -V1 + s * np.arange(th + 1)  # w = -v grows downwards with the texture rows
    rng = np.random.default_rng(seed)
    small = rng.normal(0.0, 12.0, (max(th // 24, 2), max(tw // 24, 2))).astype(np.float32)
    tex = level + cv2.resize(small, (tw, th), interpolation=cv2.INTER_CUBIC)
    keypoints = []
    for mid, axes, mu, mv in markers:
        L = arm.marker_length_m(mid)
        cell = L / n_cells
        q = STICKER_QUIET_ZONE_CELLS * cell
        pattern = np.where(cv2.aruco.generateImageMarker(d, int(mid), n_cells) > 127, PAPER_LEVEL, INK_LEVEL)
        # Q[r, c]: face cell (c right along u, r down along -v) -> marker cell via the marker's axes.
        k = np.arange(n_cells) - (n_cells - 1) / 2.0
        du, dv = np.meshgrid(k, -k)  # (r, c) -> offsets in u, v (cell units)
        xm = axes[0, 0] * du + axes[0, 1] * dv
        ym = axes[1, 0] * du + axes[1, 1] * dv
        Q = pattern[np.rint((n_cells - 1) / 2.0 - ym).astype(int), np.rint(xm + (n_cells - 1) / 2.0).astype(int)]
        cu = mu - L / 2 + cell * np.arange(n_cells + 1)
        cw = -mv - L / 2 + cell * np.arange(n_cells + 1)
        Ou, Ow = _overlap(eu, cu) / s, _overlap(ew, cw) / s
        qu = _overlap(eu, np.array([mu - L / 2 - q, mu + L / 2 + q]))[:, 0] / s
        qw = _overlap(ew, np.array([-mv - L / 2 - q, -mv + L / 2 + q]))[:, 0] / s
        cov_quiet = np.outer(qw, qu)
        cov_square = np.outer(Ow.sum(axis=1), Ou.sum(axis=1))
        tex = tex * (1 - cov_quiet) + PAPER_LEVEL * (cov_quiet - cov_square) + Ow @ Q.astype(np.float64) @ Ou.T
        keypoints.append(arm.marker_corners_in_link(mid))
    Wc, Hc = tw * s, th * s
    centre_uv = np.array([U0 + Wc / 2, V1 - Hc / 2])
    T_link_card = np.eye(4)
    T_link_card[:3, :3] = R
    T_link_card[:3, 3] = c + R[:, 0] * centre_uv[0] + R[:, 1] * centre_uv[1]
    kp_link = np.concatenate(keypoints)
    kp_card = (kp_link - T_link_card[:3, 3]) @ R
    kp_card[:, 2] = 0.0
    target = PlanarTarget(f"{name}_face", np.clip(np.rint(tex), 0, 255).astype(np.uint8), Wc, Hc, kp_card)
    return Card(link_index, target, T_link_card, tuple(int(m[0]) for m in markers))


def face_cards(arm: ArmDescription, box: LinkBox, stickers: dict[int, PlanarTarget],
                used: set[int], seed: int) -> list[Card]:
    """The six faces of ``box``: a face whose markers are all axis-aligned on it is one card with the
    markers printed in its texture; otherwise it is tiled into marker stickers and filler cards."""
    li = arm.link_names.index(box.link)
    lo, hi = np.asarray(box.lo, dtype=np.float64), np.asarray(box.hi, dtype=np.float64)
    size, mid = hi - lo, 0.5 * (lo + hi)
    eye = np.eye(3)
    cards: list[Card] = []
    for a in range(3):
        for s in (-1.0, 1.0):
            n = s * eye[a]
            u = eye[(a + 1) % 3]
            v = np.cross(n, u)
            c = mid.copy()
            c[a] = hi[a] if s > 0 else lo[a]
            W, H = size[(a + 1) % 3], size[(a + 2) % 3]
            R = np.column_stack([u, v, n])
            on_face = []
            for mid_ in arm.markers_on(box.link):
                if mid_ in used:
                    continue
                T = arm.T_link_marker(mid_).matrix
                p, z = T[:3, 3], T[:3, 2]
                du, dv = float((p - c) @ u), float((p - c) @ v)
                if z @ n < 0.999 or abs(float((p - c) @ n)) > 2e-3 or abs(du) > W / 2 or abs(dv) > H / 2:
                    continue
                on_face.append((mid_, T, du, dv))
            aligned = [(m, _axis_aligned(T, u, v), du, dv) for m, T, du, dv in on_face]
            if on_face and all(ax is not None for _, ax, _, _ in aligned):
                used.update(m for m, _, _, _ in on_face)
                cards.append(_baked_face(arm, li, box.link, box.level, R, c, W, H, aligned,  # type: ignore[arg-type]
                                         seed + len(cards)))
                continue
            rects = []
            for mid_, T, du, dv in on_face:
                tgt = stickers[mid_]
                half = 0.5 * tgt.width_m
                ex, ey = T[:3, 0], T[:3, 1]
                hu = half * (abs(ex @ u) + abs(ey @ u))
                hv = half * (abs(ex @ v) + abs(ey @ v))
                rects.append((du - hu, du + hu, dv - hv, dv + hv))
                used.add(mid_)
                cards.append(Card(li, tgt, np.array(T, dtype=np.float64), (mid_,)))
            # Guillotine the face along every sticker edge; merge uncovered cells along u per band.
            us = sorted({-W / 2, W / 2, *(min(max(x, -W / 2), W / 2) for r in rects for x in r[:2])})
            vs = sorted({-H / 2, H / 2, *(min(max(y, -H / 2), H / 2) for r in rects for y in r[2:])})
            for j in range(len(vs) - 1):
                v0, v1 = vs[j], vs[j + 1]
                if v1 - v0 < 1e-6:
                    continue
                run: list[float] = []
                for i in range(len(us) - 1):
                    u0, u1 = us[i], us[i + 1]
                    cu, cv = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
                    covered = any(r[0] <= cu <= r[1] and r[2] <= cv <= r[3] for r in rects)
                    if not covered and u1 - u0 > 1e-6:
                        run = [run[0] if run else u0, u1]
                    if (covered or i == len(us) - 2) and run:
                        a0, a1 = run
                        tgt = flat_target(f"{box.link}_body", a1 - a0, cast(float, v1 - v0), level=box.level,
                                          seed=seed + len(cards))
                        T = np.eye(4)
                        T[:3, :3] = R
                        T[:3, 3] = c + u * (0.5 * (a0 + a1)) + v * (0.5 * (v0 + v1))
                        cards.append(Card(li, tgt, T))
                        run = []
    return cards


def inside_quad(pts: NDArray[np.float64], quad: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which of ``pts`` (N, 2) lie inside the convex quadrilateral ``quad`` (4, 2), either winding."""
    e = np.roll(quad, -1, axis=0) - quad  # (4, 2)
    rel = pts[:, None, :] - quad[None]  # (N, 4, 2)
    cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
    return np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)
