"""What several commands share: opening inputs with a camera, parsing lists, serving a viewer, and
how a run ends (exit codes, the files written)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from robosight.cli.app import EXIT_INTERRUPTED  # noqa: F401


def open_input(source: Path, camera: Path | None):
    """(source, camera model or None, is_video) for an image, folder or video and an optional camera
    file (checked against the input's image size, see :func:`_load_camera_for`)."""
    from robosight.errors import InputError
    from robosight.io import VideoSource, open_source

    if not source.exists():
        raise InputError(f"input not found: {source}")
    cam = load_camera_for(camera, source) if camera is not None else None
    src = open_source(source, cam)
    return src, cam, isinstance(src, VideoSource)


def first_image(source: Path):
    """(path, image) of the input's first frame: the image, the first image of a folder, or the first
    frame of a video; image None if it cannot be read."""
    import cv2

    first = source
    if source.is_dir():
        from robosight.io.sources import IMAGE_SUFFIXES

        files = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        first = files[0] if files else source
    img = cv2.imread(str(first)) if first.is_file() else None
    if img is None and first.is_file():  # not an image: try it as a video
        cap = cv2.VideoCapture(str(first))
        ok, frame = cap.read()
        cap.release()
        img = frame if ok else None
    return first, img


def load_camera_for(camera: Path, source: Path):
    """Load the camera file; if it records no image size (OpenCV's sample files don't), take the size
    of the input's first frame. A camera made for another image size than the input's first frame is an
    :class:`InputError` naming both sizes (rather than every frame being skipped)."""
    from robosight.camera import load_camera
    from robosight.errors import CameraFileError, InputError

    try:
        cam = load_camera(camera)
    except CameraFileError as exc:
        if exc.field not in ("image_width", "image_height"):
            raise
        cam = None
    first, img = first_image(source)
    if img is None:
        return cam if cam is not None else load_camera(camera)  # no size to check / the original error
    size = (img.shape[1], img.shape[0])
    if cam is None:
        return load_camera(camera, image_size=size)
    if cam.size != size:
        raise InputError(f"{camera} is for {cam.width}x{cam.height} images but {first} is {size[0]}x{size[1]}: "
                         "use the camera file calibrated at this resolution")
    return cam



def split_classes(classes: Optional[str]) -> Optional[list[str]]:
    return [c.strip() for c in classes.split(",") if c.strip()] if classes else None



TRACKER_CHOICES = ("botsort", "bytetrack", "sort", "ocsort")


def make_tracker_factory(name: str, cmc: bool = False):
    """A zero-argument factory of fresh trackers for a CLI tracker name (see TRACKER_CHOICES)."""
    from robosight.errors import InputError
    from robosight.track import (
        OCSORT,
        SORT,
        BoTSORT,
        BoTSORTConfig,
        ByteTrack,
        ByteTrackConfig,
        OCSORTConfig,
        SORTConfig,
    )

    kinds = {"botsort": (BoTSORT, BoTSORTConfig), "bytetrack": (ByteTrack, ByteTrackConfig),
             "sort": (SORT, SORTConfig), "ocsort": (OCSORT, OCSORTConfig)}
    key = name.strip().lower()
    if key not in kinds:
        raise InputError(f"--tracker must be one of {', '.join(TRACKER_CHOICES)}, got '{name}'")
    cls, cfg_cls = kinds[key]
    config = cfg_cls(cmc="sparse_flow" if cmc else None)
    return lambda: cls(config)



def print_arm_table(title: str, rows) -> None:
    from rich import box
    from rich.console import Console
    from rich.table import Table

    from robosight.apps.arm import TABLE_COLUMNS, table_rows

    console = Console()
    if not console.is_terminal:
        console = Console(width=110)
    table = Table(title=title, box=box.SIMPLE_HEAD)
    for col in TABLE_COLUMNS:
        table.add_column(col, justify="left" if col == "joint" else "right", no_wrap=True)
    for row in table_rows(rows):
        table.add_row(*row)
    console.print(table)



def serve_until_interrupted(viewers: list) -> None:
    """Keep a live viewer's web server up after the run (its data is complete) until Ctrl-C."""
    import time

    for v in viewers:
        if getattr(v, "web_url", None):
            typer.echo(f"the viewer keeps serving {v.web_url}; press Ctrl-C to stop it")
            try:
                while True:
                    time.sleep(0.5)
            except KeyboardInterrupt:
                pass
            finally:
                v.shutdown()
