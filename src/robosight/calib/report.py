"""Human-readable calibration reports: Markdown text and two PNGs (corner coverage, per-view error).

The PNGs are drawn with matplotlib when it is installed (``pip install 'robosight[plots]'``) and with
OpenCV otherwise, so they always exist.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.errors import InputError
from robosight.files import check_all_writable, publish, temp_sibling

if TYPE_CHECKING:
    from robosight.calib.intrinsics import CalibrationResult, Observation, ViewSelection

_UNITS = {"fx": "px", "fy": "px", "cx": "px", "cy": "px"}


def spell_options(text: str, option_names: Mapping[str, str] | None) -> str:
    """``text`` with the options it names in the library's spelling (``max_views=6``,
    ``reject_outliers=True``) in the caller's: ``option_names`` maps parameter names to names such as a
    CLI's flags (``{"max_views": "--max-views"}`` gives ``--max-views 6``; ``=True`` gives the bare
    flag). Names not in the mapping, and ``=False``, are left as they are; None leaves the text alone.

    >>> spell_options("max_views=6 reached; consider reject_outliers=True", {"max_views": "--max-views",
    ...               "reject_outliers": "--reject-outliers"})
    '--max-views 6 reached; consider --reject-outliers'
    """
    if not option_names:
        return text
    names = "|".join(re.escape(n) for n in sorted(option_names, key=len, reverse=True))

    def spelled(m: re.Match[str]) -> str:
        flag, value = option_names[m.group(1)], m.group(2)
        return flag if value == "True" else f"{flag} {value}"

    return re.sub(rf"\b({names})=(True|[-+]?\d+(?:\.\d+)?)(?!\w)", spelled, text)


#: How :func:`views_used` counts the dropped views of one kind when there are too many to name.
_DROP_GROUPS = {"blurred": ("blurred", "blurred"),
                "redundant": ("adds no new image cells or tilt", "add no new image cells or tilt"),
                "outlier": ("outlier, removed and re-solved", "outliers, removed and re-solved")}


def dropped_views(result: CalibrationResult, max_named: int = 4) -> str:
    """Why the views found but not in the final solve are not in it (``""`` when none): each by name and
    reason when there are at most ``max_named`` (``"left03.jpg (adds no new image cells or tilt);
    left11.jpg (blurred: ...)"``), else counted by reason (``"38 add no new image cells or tilt, 2
    blurred"``). Options are named as the library spells them (:func:`spell_options` respells them)."""
    dropped = result.dropped
    if len(dropped) <= max_named:
        return "; ".join(f"{name} ({reason})" for name, _, reason in dropped)
    counts: dict[str, int] = {}
    for _, kind, _ in dropped:
        counts[kind] = counts.get(kind, 0) + 1
    parts = []
    for kind, n in counts.items():
        if kind == "max_views" and result.selection is not None:
            parts.append(f"{n} over max_views={result.selection.max_views}")
        else:
            one, many = _DROP_GROUPS.get(kind, (kind, kind))
            parts.append(f"{n} {one if n == 1 else many}")
    return ", ".join(parts)


def views_used(result: CalibrationResult, max_named: int = 4) -> str:
    """``"11 of 13 found (2 dropped: ...)"``: the views of the final solve against the views where the
    pattern was found, and why the others are not in it (:func:`dropped_views`)."""
    text = f"{result.n_views_used} of {result.n_views_found} found"
    if not result.dropped:
        return text
    return f"{text} ({len(result.dropped)} dropped: {dropped_views(result, max_named)})"


def report_markdown(result: CalibrationResult, selection: ViewSelection | None = None,
                    option_names: Mapping[str, str] | None = None) -> str:
    """The calibration as Markdown: RMS, intrinsics +- 1 sigma, distortion, views used of the views
    found, per-view errors (outliers marked), warnings, coverage and the view selection log (``selection``,
    default the result's own). ``option_names`` respells the options it names (see
    :func:`spell_options`); without it they read as the library spells them (``max_views=6``)."""
    if selection is None:
        selection = result.selection
    cam = result.camera
    lines = ["# Camera calibration report", ""]
    verdict = "**ILL-CONDITIONED** — do not trust these intrinsics" if result.ill_conditioned else "well conditioned"
    lines += [
        f"- Model: {result.model}, {result.n_dist} distortion coefficients; image {cam.width}x{cam.height} px",
        f"- Views used: {views_used(result)}",
        (f"- Reprojection RMS: **{result.rms_px:.3f} px** (RMS point distance, as OpenCV's calibrateCamera; "
        f"per coordinate {result.rms_per_coordinate_px:.3f} px)"),
        (f"- Coverage: {100 * result.coverage:.0f}% of the image cells hold a corner; "
        f"largest board tilt {result.max_tilt_deg:.0f} deg"),
        f"- Conditioning: {verdict}",
        "",
        "## Intrinsics (1 sigma)",
        "",
        "| parameter | value | 1 sigma | unit |",
        "|---|---:|---:|---|",
    ]
    values = _param_values(result)
    for name in result.param_names:
        v = values.get(name, float("nan"))
        s = result.std.get(name, float("nan"))
        lines.append(f"| {name} | {v:.6g} | {s:.3g} | {_UNITS.get(name, '')} |")
    lines += ["", f"Distortion coefficients (OpenCV order): `{np.array2string(cam.dist, precision=6, separator=', ')}`",
              "", ("Uncertainties assume the model is right and independent corner noise: treat them as a lower "
              "bound on the real error."), ""]
    if result.k3_check:
        k = result.k3_check
        lines += [(f"Check: re-solved with k3 fixed at 0: fx {k['fx_fixed_k3']:.1f} px "
                  f"({100 * k['fx_change']:+.1f}%), RMS {k['rms_fixed_k3']:.3f} px ({100 * k['rms_change']:+.1f}%)."), ""]
    lines += ["## Warnings", ""]
    lines += [f"- {w}" for w in result.warnings] or ["- none"]
    lines += ["", "## Per-view errors", "", "| view | RMS (px) | corners | tilt (deg) | status |", "|---|---:|---:|---:|---|"]
    for view in result.views:
        status = ("outlier, removed" if view.outlier and not view.used else "**outlier**" if view.outlier
                  else "not used" if not view.used else "ok")
        lines.append(f"| {view.name} | {view.rms_px:.3f} | {view.n_points} | {view.tilt_deg:.0f} | {status} |")
    if selection is not None:
        lines += ["", "## View selection", "",
                  (f"Blur threshold: sharpness (variance of Laplacian in the board's box) >= "
                  f"{selection.blur_threshold:.1f} (median {selection.median_sharpness:.1f}; a view is "
                  f"called blurred only when it is a clear low outlier of the set, whose log sharpness "
                  f"spreads by {selection.sharpness_spread:.2f})."), "",
                  "| view | kept | reason |", "|---|---|---|"]
        lines += [f"| {d.name} | {'yes' if d.kept else 'no'} | {d.reason} |" for d in selection.decisions]
    if result.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in result.notes]
    return spell_options("\n".join(lines) + "\n", option_names)


def _param_values(result: CalibrationResult) -> dict[str, float]:
    cam = result.camera
    vals = {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy}
    names: tuple[str, ...]
    if result.model == "fisheye":
        names = ("k1", "k2", "k3", "k4")
    else:
        names = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y")
    vals.update({n: float(d) for n, d in zip(names, cam.dist)})
    return vals


def corner_density(observations: Sequence[Observation], image_size: tuple[int, int],
                   cell_px: int = 32) -> NDArray[np.float64]:
    """Corner counts on a grid of ``cell_px`` cells over the image, shape (rows, cols)."""
    w, h = image_size
    gw, gh = int(np.ceil(w / cell_px)), int(np.ceil(h / cell_px))
    dens = np.zeros((gh, gw))
    for o in observations:
        uv = o.image_points
        c = np.clip(((uv[:, 0] + 0.5) // cell_px).astype(int), 0, gw - 1)
        r = np.clip(((uv[:, 1] + 0.5) // cell_px).astype(int), 0, gh - 1)
        np.add.at(dens, (r, c), 1)
    return dens


def save_report_images(result: CalibrationResult, observations: Sequence[Observation],
                       folder: str | Path, overwrite: bool = False) -> list[Path]:
    """Write ``coverage.png`` (corner density over the image) and ``view_errors.png`` (per-view RMS bar
    chart, outliers in red) into ``folder`` (created if missing), each atomically; existing files are
    refused unless ``overwrite``. Returns their paths."""
    d = Path(folder)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create report folder {d}: {exc.strerror or exc}") from None
    cov_path, err_path = d / "coverage.png", d / "view_errors.png"
    check_all_writable([cov_path, err_path], overwrite)
    size = result.camera.size
    dens = corner_density(observations, size)
    tmp = [temp_sibling(cov_path, overwrite), temp_sibling(err_path, overwrite)]
    try:
        try:
            import matplotlib

            matplotlib.use("Agg")
            _mpl_coverage(dens, size, observations, tmp[0])
            _mpl_errors(result, tmp[1])
        except ImportError:
            _write(tmp[0], _cv_coverage(dens, size, observations))
            _write(tmp[1], _cv_errors(result))
        publish(tmp[0], cov_path, overwrite)
        publish(tmp[1], err_path, overwrite)
    finally:
        for t in tmp:
            t.unlink(missing_ok=True)
    return [cov_path, err_path]


def _write(path: Path, img: NDArray) -> None:
    if not cv2.imwrite(str(path), img):
        raise InputError(f"cannot write {path}")


# ----- matplotlib ------------------------------------------------------------------------------------
def _mpl_coverage(dens, size, observations, path: Path) -> None:
    import matplotlib.pyplot as plt

    w, h = size
    fig, ax = plt.subplots(figsize=(8, 8 * h / w + 0.6), dpi=100)
    im = ax.imshow(dens, extent=(-0.5, w - 0.5, h - 0.5, -0.5), cmap="viridis", interpolation="nearest")
    for o in observations:
        ax.plot(o.image_points[:, 0], o.image_points[:, 1], ".", ms=1.5, color="white", alpha=0.6)
    ax.set_title(f"Corner coverage: {len(observations)} views, {sum(o.n_points for o in observations)} corners")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    fig.colorbar(im, ax=ax, label="corners per cell")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _mpl_errors(result, path: Path) -> None:
    import matplotlib.pyplot as plt

    names = result.view_names
    rms = result.per_view_rms_px
    colors = ["tab:red" if v.outlier else ("tab:gray" if not v.used else "tab:blue") for v in result.views]
    fig, ax = plt.subplots(figsize=(max(6, 0.4 * len(names) + 2), 4), dpi=100)
    ax.bar(range(len(names)), rms, color=colors)
    ax.axhline(result.rms_px, color="k", ls="--", lw=1, label=f"overall RMS {result.rms_px:.3f} px")
    ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("RMS reprojection error (px)")
    ax.set_title("Per-view reprojection error (red: outlier)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ----- OpenCV fallback -------------------------------------------------------------------------------
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _cv_coverage(dens, size, observations) -> NDArray[np.uint8]:
    w, h = size
    top, bottom, side = 40, 50, 20
    canvas = np.full((h + top + bottom, w + 2 * side, 3), 255, np.uint8)
    norm = np.clip(255 * dens / max(dens.max(), 1), 0, 255).astype(np.uint8)
    heat = cv2.applyColorMap(cv2.resize(norm, (w, h), interpolation=cv2.INTER_NEAREST), cv2.COLORMAP_VIRIDIS)
    heat[cv2.resize((dens == 0).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0] = (40, 40, 40)
    for o in observations:
        for u, v in o.image_points:
            cv2.circle(heat, (round(u), round(v)), 1, (255, 255, 255), -1, cv2.LINE_AA)
    canvas[top:top + h, side:side + w] = heat
    cv2.rectangle(canvas, (side - 1, top - 1), (side + w, top + h), (0, 0, 0), 1)
    n = sum(o.n_points for o in observations)
    cv2.putText(canvas, f"Corner coverage: {len(observations)} views, {n} corners", (side, 27), _FONT, 0.7,
                (0, 0, 0), 2, cv2.LINE_AA)
    # colour bar
    bar_w = min(300, w - 200)
    ramp = cv2.applyColorMap(np.tile(np.linspace(0, 255, bar_w).astype(np.uint8), (14, 1)), cv2.COLORMAP_VIRIDIS)
    y0 = top + h + 18
    canvas[y0:y0 + 14, side:side + bar_w] = ramp
    cv2.putText(canvas, "0", (side, y0 + 30), _FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(canvas, f"{int(dens.max())} corners/cell", (side + bar_w - 90, y0 + 30), _FONT, 0.45, (0, 0, 0), 1,
                cv2.LINE_AA)
    cv2.putText(canvas, "grey: no corner", (side + bar_w + 20, y0 + 12), _FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return canvas


def _cv_errors(result) -> NDArray[np.uint8]:
    views = result.views
    n = len(views)
    bar, gap = 28, 10
    left, right, top, bottom = 70, 20, 50, 110
    plot_h = 300
    width = max(500, left + right + n * (bar + gap))
    canvas = np.full((top + plot_h + bottom, width, 3), 255, np.uint8)
    rms = np.array([v.rms_px for v in views])
    ymax = float(max(rms.max(), result.rms_px) * 1.15) or 1.0
    step = _nice_step(ymax / 5)
    def y_of(val):
        return round(top + plot_h - val / ymax * plot_h)

    for k in range(int(ymax / step) + 1):
        y = y_of(k * step)
        cv2.line(canvas, (left, y), (width - right, y), (225, 225, 225), 1)
        cv2.putText(canvas, f"{k * step:.2f}", (8, y + 5), _FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for i, v in enumerate(views):
        x0 = left + gap // 2 + i * (bar + gap)
        color = (40, 40, 220) if v.outlier else ((160, 160, 160) if not v.used else (180, 110, 30))
        cv2.rectangle(canvas, (x0, y_of(v.rms_px)), (x0 + bar, y_of(0)), color, -1)
        label = v.name if len(v.name) <= 14 else "..." + v.name[-11:]
        # rotated label: draw on a strip, rotate, paste
        strip = np.full((bar, bottom - 10, 3), 255, np.uint8)
        cv2.putText(strip, label, (2, bar // 2 + 5), _FONT, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
        rot = cv2.rotate(strip, cv2.ROTATE_90_COUNTERCLOCKWISE)
        y1 = top + plot_h + 5
        canvas[y1:y1 + rot.shape[0], x0:x0 + rot.shape[1]] = np.minimum(
            canvas[y1:y1 + rot.shape[0], x0:x0 + rot.shape[1]], rot)
    y = y_of(result.rms_px)
    for x in range(left, width - right, 12):
        cv2.line(canvas, (x, y), (min(x + 6, width - right), y), (0, 0, 0), 1)
    cv2.line(canvas, (left, top), (left, top + plot_h), (0, 0, 0), 1)
    cv2.line(canvas, (left, top + plot_h), (width - right, top + plot_h), (0, 0, 0), 1)
    cv2.putText(canvas, f"Per-view RMS reprojection error (px); dashed: overall {result.rms_px:.3f} px",
                (10, 22), _FONT, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(canvas, "blue: used   red: outlier   grey: not used", (10, 42), _FONT, 0.45, (60, 60, 60), 1,
                cv2.LINE_AA)
    return canvas


def _nice_step(x: float) -> float:
    if x <= 0:
        return 1.0
    e = 10 ** np.floor(np.log10(x))
    for m in (1, 2, 2.5, 5, 10):
        if m * e >= x:
            return float(m * e)
    return float(10 * e)
