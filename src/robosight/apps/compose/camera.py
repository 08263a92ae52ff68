"""The camera model of an input: loaded, sized from the input when the file records no size, checked."""

from __future__ import annotations

from pathlib import Path

from robosight.errors import InputError


def first_image(source: Path):
    """(path, image) of the input's first frame: the image, the first readable image of a folder, or
    the first frame of a video; image None if none can be read."""
    import cv2

    from robosight.cvlog import opencv_quiet
    from robosight.errors import FrameError
    from robosight.files import is_regular_file
    from robosight.imagefile import IMAGE_SUFFIXES, VIDEO_SUFFIXES, read_image

    files = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES) if source.is_dir() else [source]
    for first in files:
        if not is_regular_file(first):
            continue
        if first.suffix.lower() in VIDEO_SUFFIXES:
            with opencv_quiet():  # FFmpeg's lines on a broken video: the caller says what is wrong
                cap = cv2.VideoCapture(str(first))
                ok, frame = cap.read()
                cap.release()
            return first, frame if ok else None
        try:
            return first, read_image(first)
        except (FrameError, InputError):
            continue
    return (files[0] if files else source), None


def load_camera_for(camera: Path, source: Path):
    """Load the camera file; if it records no image size (OpenCV's sample files don't), take the size
    of the input's first frame. A camera made for another image size than the input's first frame is an
    :class:`InputError` naming both sizes (rather than every frame being skipped)."""
    from robosight.camera import load_camera
    from robosight.errors import CameraFileError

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

