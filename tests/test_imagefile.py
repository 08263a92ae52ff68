"""read_image: the one image reader returns faithful (H, W, 3) uint8 BGR or says why not: truncated
JPEG/PNG, corrupt data, 16-bit or float images and transparent pixels are refused, naming the file."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.errors import FrameError, InputError
from robosight.imagefile import (
    check_complete,
    decode_image,
    read_image,
    read_image_gray,
)

REAL_IMAGES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real" / "images"


def scene(h: int = 96, w: int = 128) -> np.ndarray:
    """A smooth colour image with texture (so JPEG has real scans to cut)."""
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([x * 2, y * 2, (x + y)], axis=-1).astype(np.float64)
    img += rng.normal(0, 20, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def encode(ext: str, image: np.ndarray, params: tuple[int, ...] = ()) -> bytes:
    ok, buf = cv2.imencode(ext, image, list(params))
    assert ok
    return buf.tobytes()


def write(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


# ----- good files --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("ext", "params"),
    [
        (".jpg", ()),
        (".jpg", (cv2.IMWRITE_JPEG_PROGRESSIVE, 1)),
        (".jpg", (cv2.IMWRITE_JPEG_RST_INTERVAL, 2)),
        (".png", ()),
        (".bmp", ()),
    ],
    ids=["jpeg", "jpeg-progressive", "jpeg-restart-markers", "png", "bmp"],
)
def test_a_good_file_reads_as_hxwx3_uint8_bgr(tmp_path: Path, ext: str, params: tuple[int, ...]) -> None:
    img = scene()
    path = write(tmp_path, f"good{ext}", encode(ext, img, params))
    out = read_image(path)
    assert out.shape == img.shape and out.dtype == np.uint8
    np.testing.assert_array_equal(out, cv2.imread(str(path), cv2.IMREAD_COLOR))
    if ext != ".jpg":
        np.testing.assert_array_equal(out, img)  # lossless formats: exactly the pixels written


def test_bytes_after_the_end_of_image_are_ignored(tmp_path: Path) -> None:
    data = encode(".jpg", scene())
    for tail in (b"\0" * 300, b"MotionPhoto_Data" + os.urandom(64)):  # zero padding, a phone's trailer
        np.testing.assert_array_equal(read_image(write(tmp_path, "tail.jpg", data + tail)), decode_image(data))
    png = encode(".png", scene())
    np.testing.assert_array_equal(read_image(write(tmp_path, "tail.png", png + b"\0" * 50)), scene())


@pytest.mark.parametrize("name", ["bus.jpg", "zidane.jpg"])
def test_real_camera_jpegs_pass_the_completeness_check(name: str) -> None:
    path = REAL_IMAGES / name
    if not path.is_file():
        pytest.skip(f"{path} absent")
    img = read_image(path)
    assert img.ndim == 3 and img.shape[2] == 3
    with pytest.raises(FrameError, match="truncated JPEG"):
        check_complete(path.read_bytes()[: path.stat().st_size // 2], name)


def test_grey_is_three_equal_channels_and_read_gray_returns_it_as_stored(tmp_path: Path) -> None:
    grey = cv2.cvtColor(scene(), cv2.COLOR_BGR2GRAY)
    path = write(tmp_path, "grey.png", encode(".png", grey))
    bgr = read_image(path)
    assert bgr.shape == (*grey.shape, 3)
    for c in range(3):
        np.testing.assert_array_equal(bgr[:, :, c], grey)
    np.testing.assert_array_equal(read_image_gray(path), grey)
    colour = write(tmp_path, "colour.png", encode(".png", scene()))
    np.testing.assert_array_equal(read_image_gray(colour), cv2.cvtColor(scene(), cv2.COLOR_BGR2GRAY))


def test_a_fully_opaque_alpha_channel_is_dropped(tmp_path: Path) -> None:
    bgra = cv2.cvtColor(scene(), cv2.COLOR_BGR2BGRA)
    path = write(tmp_path, "opaque.png", encode(".png", bgra))
    np.testing.assert_array_equal(read_image(path), scene())
    np.testing.assert_array_equal(read_image_gray(path), cv2.cvtColor(scene(), cv2.COLOR_BGR2GRAY))


# ----- refused files -----------------------------------------------------------------------------
def test_a_truncated_jpeg_is_refused_though_opencv_decodes_it_grey(tmp_path: Path) -> None:
    data = encode(".jpg", scene(240, 320))
    path = write(tmp_path, "cut.jpg", data[: len(data) // 2])
    # cv2.imread fills the missing rows grey and returns the image as if it were good (imdecode of the
    # same bytes returns None in some OpenCV builds): the reason read_image checks the structure itself.
    half_grey = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if half_grey is not None:
        assert half_grey.shape == (240, 320, 3)
        assert np.all(half_grey[-8:] == half_grey[-1, -1])  # the lost part: one flat colour
    with pytest.raises(FrameError, match="truncated JPEG") as info:
        read_image(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("progressive", [False, True], ids=["baseline", "progressive"])
@pytest.mark.parametrize("keep", [4, 20, 0.3, 0.7, -2, -1])
def test_a_jpeg_cut_anywhere_before_its_end_marker_is_refused(tmp_path: Path, keep: float, progressive: bool) -> None:
    data = encode(".jpg", scene(), (cv2.IMWRITE_JPEG_PROGRESSIVE, int(progressive)))
    n = int(len(data) * keep) if isinstance(keep, float) else keep if keep > 0 else len(data) + keep
    with pytest.raises(FrameError, match="truncated JPEG"):
        read_image(write(tmp_path, "cut.jpg", data[:n]))


def test_a_truncated_jpeg_padded_with_zeros_to_its_old_size_is_refused(tmp_path: Path) -> None:
    data = encode(".jpg", scene())
    padded = data[: len(data) // 2] + b"\0" * (len(data) - len(data) // 2)
    with pytest.raises(FrameError, match="truncated JPEG"):
        read_image(write(tmp_path, "padded.jpg", padded))


@pytest.mark.parametrize("keep", [10, 40, 0.5, -12, -1])
def test_a_truncated_png_is_refused(tmp_path: Path, keep: float) -> None:
    data = encode(".png", scene())
    n = int(len(data) * keep) if isinstance(keep, float) else keep if keep > 0 else len(data) + keep
    path = write(tmp_path, "cut.png", data[:n])
    with pytest.raises(FrameError, match="truncated PNG") as info:
        read_image(path)
    assert str(path) in str(info.value)


def test_a_16_bit_png_is_refused_not_scaled(tmp_path: Path) -> None:
    deep = (scene().astype(np.uint16) * 257)
    path = write(tmp_path, "deep.png", encode(".png", deep))
    assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED).dtype == np.uint16  # premise
    with pytest.raises(FrameError, match=r"16-bit image \(uint16\); robosight reads 8-bit images") as info:
        read_image(path)
    assert str(path) in str(info.value)
    with pytest.raises(FrameError, match="16-bit"):
        read_image_gray(write(tmp_path, "deep_grey.png", encode(".png", deep[:, :, 0])))


def test_a_float_tiff_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "float.tiff", encode(".tiff", scene().astype(np.float32) / 255))
    with pytest.raises(FrameError, match="floating-point image"):
        read_image(path)


def test_transparent_pixels_are_refused(tmp_path: Path) -> None:
    bgra = cv2.cvtColor(scene(), cv2.COLOR_BGR2BGRA)
    bgra[:10, :10, 3] = 0
    path = write(tmp_path, "transparent.png", encode(".png", bgra))
    with pytest.raises(FrameError, match="100 of 12288 pixels are transparent") as info:
        read_image(path)
    assert str(path) in str(info.value)
    with pytest.raises(FrameError, match="transparent"):
        read_image_gray(path)


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (b"", "empty"),
        (b"this is no image at all", "not a readable image"),
        (b"\x89PNG\r\n\x1a\n" + b"\0\0\0\x0dIHDR" + b"\xff" * 17 + b"\0\0\0\0IEND\xaeB`\x82", "not a readable image"),
    ],
    ids=["empty", "text", "png-with-a-broken-header"],
)
def test_a_corrupt_file_is_refused(tmp_path: Path, data: bytes, words: str) -> None:
    path = write(tmp_path, "bad.png", data)
    with pytest.raises(FrameError, match=words) as info:
        read_image(path)
    assert str(path) in str(info.value)


def test_only_regular_files_are_read(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        read_image(tmp_path / "missing.jpg")
    (tmp_path / "folder.jpg").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        read_image(tmp_path / "folder.jpg")
    if hasattr(os, "mkfifo"):
        fifo = tmp_path / "pipe.jpg"
        os.mkfifo(fifo)
        with pytest.raises(InputError, match="FIFO"):  # and does not hang waiting for a writer
            read_image(fifo)
