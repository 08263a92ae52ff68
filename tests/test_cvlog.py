"""Native noise stays off the terminal. libjpeg (inside OpenCV) prints its warnings with fprintf on fd 2
("Corrupt JPEG data: bad Huffman code", "... N extraneous bytes before marker 0xc4"), past Python and past
OpenCV's own log level. A JPEG whose header is sound but whose scan data is damaged must be refused in one
line by every reader (image files, stream frames, bag and DDS messages) with nothing from libjpeg on
stderr; one whose only fault is stray bytes between segments still decodes, silently, to the same pixels.
Checked in child processes whose fd 2 is read (an in-process capture could not see C's writes)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.cvlog import imdecode_quiet, libjpeg_damage, native_stderr_captured

CHILD_TIMEOUT_S = 120


def scene(h: int = 120, w: int = 160) -> np.ndarray:
    """A textured colour image (so its JPEG has a real scan to damage)."""
    rng = np.random.default_rng(5)
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([x * 2, y * 2, x + y], axis=-1).astype(np.float64) + rng.normal(0, 20, (h, w, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def _scan_start(jpeg: bytes) -> int:
    sos = jpeg.index(b"\xff\xda")
    return sos + 2 + ((jpeg[sos + 2] << 8) | jpeg[sos + 3])


def clean_jpeg() -> bytes:
    return cv2.imencode(".jpg", scene())[1].tobytes()


def garbage_scan_jpeg() -> bytes:
    """Header and markers sound, the scan replaced by random bytes (no 0xFF: no marker inside), then EOI."""
    jpeg = clean_jpeg()
    start = _scan_start(jpeg)
    garbage = np.random.default_rng(9).integers(0, 255, len(jpeg) - 2 - start, dtype=np.uint8).tobytes()
    return jpeg[:start] + garbage + b"\xff\xd9"


def short_scan_jpeg() -> bytes:
    """Half the scan, then EOI: the structure is complete, the image data are not."""
    jpeg = clean_jpeg()
    start = _scan_start(jpeg)
    return jpeg[:start + (len(jpeg) - 2 - start) // 2] + b"\xff\xd9"


def extraneous_jpeg() -> bytes:
    """Seven stray bytes between two segments (before the first DHT): libjpeg skips them, with a warning."""
    jpeg = clean_jpeg()
    at = jpeg.index(b"\xff\xc4")
    return jpeg[:at] + b"\x00\x11\x22junk" + jpeg[at:]


def truncated_jpeg() -> bytes:
    """The first 60 % of the file: no EOI (the file reader and the stream checks find this before decoding)."""
    jpeg = clean_jpeg()
    return jpeg[:len(jpeg) * 6 // 10]


KINDS = {"clean": clean_jpeg, "garbage_scan": garbage_scan_jpeg, "short_scan": short_scan_jpeg,
         "extraneous": extraneous_jpeg, "truncated": truncated_jpeg}
DAMAGED = ("garbage_scan", "short_scan", "truncated")

# Each reader decodes every kind in one child process and prints {kind: what came back}.
CHILD = r"""
import json, sys
from pathlib import Path
import numpy as np
import cv2
kinds = {p.stem: p.read_bytes() for p in sorted(Path(sys.argv[1]).glob("*.jpg"))}
reader = sys.argv[2]
def describe(image):
    return {"shape": list(image.shape), "sum": int(np.asarray(image, np.int64).sum())}
out = {}
for kind, data in kinds.items():
    try:
        if reader == "file":
            from robosight.imagefile import read_image
            out[kind] = describe(read_image(Path(sys.argv[1]) / f"{kind}.jpg"))
        elif reader == "stream":
            from robosight.io.streams.jpeg import decode_jpeg
            image, error = decode_jpeg(data)
            out[kind] = describe(image) if image is not None else {"error": error}
        elif reader == "bag":
            from rosbags.typesys import Stores, get_typestore
            from robosight.io.ros.messages import compressed_to_array
            store = get_typestore(Stores.ROS2_HUMBLE)
            msg = store.types["sensor_msgs/msg/CompressedImage"](
                header=store.types["std_msgs/msg/Header"](
                    stamp=store.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="c"),
                format="jpeg", data=np.frombuffer(data, np.uint8))
            out[kind] = describe(compressed_to_array(msg))
        elif reader == "dds":
            from types import SimpleNamespace
            from robosight.io.ros.dds.convert import image_from_compressed
            out[kind] = describe(image_from_compressed(SimpleNamespace(data=data, format="jpeg")))
        elif reader == "opencv":  # the bare call, to prove the child's fd 2 shows libjpeg's lines
            out[kind] = describe(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR))
    except Exception as exc:
        out[kind] = {"error": f"{type(exc).__name__}: {exc}"}
print(json.dumps(out))
"""


def _child(tmp_path: Path, reader: str) -> tuple[dict, str]:
    folder = tmp_path / "jpegs"
    folder.mkdir(exist_ok=True)
    for kind, make in KINDS.items():
        (folder / f"{kind}.jpg").write_bytes(make())
    p = subprocess.run([sys.executable, "-c", CHILD, str(folder), reader], capture_output=True, text=True,
                       stdin=subprocess.DEVNULL, timeout=CHILD_TIMEOUT_S, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout), p.stderr


def test_bare_opencv_prints_libjpeg_warnings_on_fd_2(tmp_path):
    """What the readers prevent: the same bytes through cv2.imdecode write libjpeg's lines to fd 2."""
    out, err = _child(tmp_path, "opencv")
    assert "Corrupt JPEG data" in err and "extraneous bytes before marker" in err
    assert "shape" in out["garbage_scan"]  # and OpenCV hands back an image made of garbage


@pytest.mark.parametrize("reader", ["file", "stream", "bag", "dds"])
def test_a_damaged_scan_is_refused_and_libjpeg_says_nothing(tmp_path, reader):
    if reader == "bag":
        pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")
    out, err = _child(tmp_path, reader)
    assert err == ""
    for kind in DAMAGED:
        error = out[kind].get("error", "")
        assert error and "\n" not in error, (kind, out[kind])
        assert kind == "truncated" or "corrupt JPEG" in error, (kind, error)  # a cut file: its own reason
    assert out["extraneous"] == out["clean"] and "shape" in out["clean"]  # stray bytes: the same pixels


def detect_in_a_child(tmp_path, name: str, data: bytes) -> subprocess.CompletedProcess:
    """``robosight detect`` (colour blobs) run in its own process on one image file holding ``data``."""
    image = tmp_path / name
    image.write_bytes(data)
    return subprocess.run([sys.executable, "-m", "robosight", "detect", str(image), "--model", "color:red", "--out",
                           str(tmp_path / "out"), "--no-progress"], capture_output=True, text=True,
                          stdin=subprocess.DEVNULL, timeout=CHILD_TIMEOUT_S)


def test_detect_on_a_damaged_jpeg_file_prints_robosights_lines_only(tmp_path):
    p = detect_in_a_child(tmp_path, "damaged.jpg", garbage_scan_jpeg())
    assert p.returncode == 1  # ran, processed nothing
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("robosight: error: no frame of") and "corrupt JPEG data" in lines[0]
    assert "Corrupt JPEG data" not in p.stderr + p.stdout and "Traceback" not in p.stderr


def test_a_jpeg_with_stray_bytes_between_segments_decodes_quietly_in_the_cli(tmp_path):
    p = detect_in_a_child(tmp_path, "stray.jpg", extraneous_jpeg())
    assert p.returncode == 0 and p.stderr == ""
    assert "frames 1 (skipped 0)" in p.stdout


@pytest.mark.parametrize("source", ["camera:63", "zeros.mp4"])
def test_a_camera_or_video_that_cannot_be_opened_is_one_line_without_opencvs_warnings(tmp_path, source):
    if source.endswith(".mp4"):
        (tmp_path / source).write_bytes(bytes(100_000))
        source = str(tmp_path / source)
    p = subprocess.run([sys.executable, "-m", "robosight", "markers", "detect", source, "--out", str(tmp_path / "out"),
                        "--no-progress"], capture_output=True, text=True, stdin=subprocess.DEVNULL,
                       timeout=CHILD_TIMEOUT_S)
    assert p.returncode == 2
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("robosight: error: cannot open"), p.stderr


# ----- the helpers themselves, in process ------------------------------------------------------------
def test_imdecode_quiet_names_the_damage_and_passes_benign_warnings():
    image, problem = imdecode_quiet(garbage_scan_jpeg(), cv2.IMREAD_COLOR)
    assert image is None and problem.startswith("corrupt JPEG data (")
    image, problem = imdecode_quiet(extraneous_jpeg(), cv2.IMREAD_COLOR)
    assert problem == "" and np.array_equal(image, imdecode_quiet(clean_jpeg(), cv2.IMREAD_COLOR)[0])
    png = cv2.imencode(".png", scene())[1].tobytes()
    image, problem = imdecode_quiet(png, cv2.IMREAD_UNCHANGED)
    assert problem == "" and np.array_equal(image, scene())
    assert imdecode_quiet(b"not an image", cv2.IMREAD_COLOR) == (None, "")


@pytest.mark.parametrize(("line", "size", "damage"), [
    ("Corrupt JPEG data: bad Huffman code", 50_000, "corrupt JPEG data (bad Huffman code)"),
    ("Corrupt JPEG data: premature end of data segment", 50_000, "corrupt JPEG data (premature end of data segment)"),
    ("Premature end of JPEG file", 50_000, "corrupt JPEG data (premature end of JPEG file)"),
    ("Corrupt JPEG data: found marker 0xd9 instead of RST3", 50_000,
     "corrupt JPEG data (found marker 0xd9 instead of RST3)"),
    ("Corrupt JPEG data: 9839 extraneous bytes before marker 0xd9", 10_650,
     "corrupt JPEG data (9839 extraneous bytes before marker 0xd9)"),
    ("Corrupt JPEG data: 2 extraneous bytes before marker 0xd9", 50_000, ""),  # a webcam's padding
    ("Corrupt JPEG data: 7 extraneous bytes before marker 0xc4", 50_000, ""),  # stray bytes between segments
    ("Corrupt JPEG data: bad ICC marker", 50_000, ""),
    ("Warning: unknown JFIF revision number 3.01", 50_000, ""),
    ("Invalid SOS parameters for sequential JPEG", 50_000, ""),
])
def test_libjpeg_warnings_that_mean_made_up_pixels_are_damage(line, size, damage):
    assert libjpeg_damage([line], size) == damage


def test_other_output_on_fd_2_during_a_capture_is_passed_on(capfd):
    """Another thread may write to fd 2 while a decode is captured: its bytes are not lost."""
    with native_stderr_captured() as captured:
        os.write(2, b"Corrupt JPEG data: bad Huffman code\n")
        os.write(2, b"someone else's line\n")
    assert captured == ["Corrupt JPEG data: bad Huffman code"]
    assert capfd.readouterr().err == "someone else's line\n"
    os.write(2, b"after\n")  # fd 2 is back where it was
    assert capfd.readouterr().err == "after\n"


EXIT_WHILE_CAPTURING = r"""
import sys, threading
from robosight.cvlog import native_stderr_captured
inside, never = threading.Event(), threading.Event()
def decoding_for_ever():
    with native_stderr_captured():
        inside.set()
        never.wait()
threading.Thread(target=decoding_for_ever, daemon=True).start()
inside.wait(60)
print("robosight: error: the last line", file=sys.stderr)
"""


def test_the_main_threads_last_line_survives_a_capture_left_open_at_exit():
    """A daemon thread still decoding when the process ends must not swallow the error line."""
    p = subprocess.run([sys.executable, "-c", EXIT_WHILE_CAPTURING], capture_output=True, text=True,
                       stdin=subprocess.DEVNULL, timeout=CHILD_TIMEOUT_S)
    assert p.returncode == 0 and p.stderr == "robosight: error: the last line\n"
