"""Video writers: what they write is read back by OpenCV, demuxed by PyAV and played by headless Chromium.

Ground truth: synthetic frames (a smooth texture with a bright square that moves 6 px per frame, solid
colour patches), compared with what ``cv2.VideoCapture``, PyAV's demuxer and Chromium's <video> decode;
the MP4 box order is parsed from the file's bytes.
"""

from __future__ import annotations

import functools
import http.server
import struct
import subprocess
import sys
import threading
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.errors import InputError, MissingDependencyError
from robosight.frames import Frame, Result
from robosight.io.sinks import VideoSink
from robosight.io.video_writer import fps_fraction, open_video_writer, resolve_codec

SQUARE = 12  # side of the moving square, px
STEP = 6  # its motion per frame, px (right)


def _has_av() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


needs_av = pytest.mark.skipif(not _has_av(), reason="PyAV not installed (pip install 'robosight[video]')")
CODECS = [pytest.param("h264", marks=needs_av), "mp4v"]


def textured(w: int, h: int, seed: int = 0) -> np.ndarray:
    """A smooth BGR texture (gradients, sinusoids, blurred noise): real detail, no pixel-level noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    noise = cv2.GaussianBlur(rng.uniform(0, 255, (h, w, 3)).astype(np.float32), (0, 0), 4.0)
    base = np.stack([60 + 0.4 * x, 90 + 40 * np.sin(x / 9.0) * np.cos(y / 7.0), 50 + 0.5 * y], axis=2)
    return np.clip(0.6 * base + 0.4 * (noise - 127.0) * 3 + 40, 0, 200).astype(np.uint8)


def frame_k(k: int, w: int = 160, h: int = 120) -> np.ndarray:
    """Frame ``k``: the texture plus a white square whose top-left corner is at (8 + STEP k, 20)."""
    img = textured(w, h)
    img[20 : 20 + SQUARE, 8 + STEP * k : 8 + STEP * k + SQUARE] = 255
    return img


def square_centre(img: np.ndarray) -> tuple[float, float]:
    """(u, v) centroid of the near-white pixels (the texture stays below 201)."""
    v, u = np.nonzero(img.min(axis=2) > 230)
    assert len(u) > SQUARE * SQUARE // 2, "the square was not found"
    return float(u.mean()), float(v.mean())


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 10 * np.log10(255.0**2 / max(mse, 1e-12))


def read_all(path: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    frames = []
    try:
        while len(frames) < 1000:
            ok, img = cap.read()
            if not ok:
                break
            frames.append(img)
    finally:
        cap.release()
    return frames


def write(path: Path, frames: list[np.ndarray], codec: str, fps: float = 10.0) -> str:
    h, w = frames[0].shape[:2]
    writer = open_video_writer(path, fps, (w, h), codec)
    for img in frames:
        writer.write(img)
    writer.close()
    return writer.codec


def mp4_top_level_boxes(path: Path) -> list[str]:
    """The types of the file's top-level ISO-BMFF boxes, in order (size 1 = 64-bit size follows)."""
    data = path.read_bytes()
    boxes, offset = [], 0
    while offset + 8 <= len(data) and len(boxes) < 100:
        size, kind = struct.unpack(">I4s", data[offset : offset + 8])
        if size == 1:
            size = struct.unpack(">Q", data[offset + 8 : offset + 16])[0]
        elif size == 0:
            size = len(data) - offset
        assert size >= 8, f"bad box size {size} at {offset}"
        boxes.append(kind.decode("latin-1"))
        offset += size
    return boxes


@pytest.mark.parametrize("codec", CODECS)
def test_frames_read_back_in_order_and_close_to_what_was_written(tmp_path, codec):
    frames = [frame_k(k) for k in range(15)]
    assert write(tmp_path / "v.mp4", frames, codec) == codec
    back = read_all(tmp_path / "v.mp4")
    assert len(back) == len(frames)
    for k, (want, got) in enumerate(zip(frames, back)):
        assert got.shape == want.shape
        assert psnr(want, got) > 30.0, f"frame {k}: {psnr(want, got):.1f} dB"
        u, v = square_centre(got)
        assert abs(u - (8 + STEP * k + (SQUARE - 1) / 2)) < 1.0 and abs(v - (20 + (SQUARE - 1) / 2)) < 1.0, k


@needs_av
def test_h264_is_baseline_yuv420p_at_the_exact_rate_with_moov_before_mdat(tmp_path):
    import av

    path = tmp_path / "v.mp4"
    write(path, [frame_k(k) for k in range(8)], "h264", fps=30000 / 1001)
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        cc = stream.codec_context
        assert cc.name == "h264" and cc.profile in ("Baseline", "Constrained Baseline")
        assert cc.pix_fmt == "yuv420p" and (cc.width, cc.height) == (160, 120)
        assert stream.average_rate == Fraction(30000, 1001)
        times = [float(f.time) for f in container.decode(stream)]
    np.testing.assert_allclose(times, np.arange(8) * 1001 / 30000, atol=1e-4)
    boxes = mp4_top_level_boxes(path)
    assert "moov" in boxes and "mdat" in boxes and boxes.index("moov") < boxes.index("mdat"), boxes


@pytest.mark.parametrize("codec", CODECS)
def test_an_odd_size_gets_one_black_row_and_column(tmp_path, codec):
    frames = [frame_k(k, 101, 75) for k in range(4)]
    write(tmp_path / "odd.mp4", frames, codec)
    back = read_all(tmp_path / "odd.mp4")
    assert len(back) == 4
    for want, got in zip(frames, back):
        assert got.shape == (76, 102, 3)
        assert psnr(want[:-1, :-1], got[:74, :100]) > 30.0  # the picture, away from the padded edge
        assert got[75, :100].max() < 40 and got[:74, 101].max() < 40  # the padding is black


@pytest.mark.parametrize("codec", CODECS)
def test_a_frame_of_another_size_is_resized_to_the_first(tmp_path, codec):
    first = np.full((120, 160, 3), (30, 60, 200), np.uint8)
    other = np.full((60, 80, 3), (200, 120, 40), np.uint8)
    write(tmp_path / "v.mp4", [first, other, other], codec)
    back = read_all(tmp_path / "v.mp4")
    assert [b.shape for b in back] == [(120, 160, 3)] * 3
    assert np.abs(back[2][60, 80].astype(int) - other[0, 0]).max() <= 8


def test_rates_are_exact_fractions_and_bad_arguments_are_refused(tmp_path):
    assert fps_fraction(30000 / 1001) == Fraction(30000, 1001) and fps_fraction(12.5) == Fraction(25, 2)
    for fps in (0, -1.0, float("nan"), float("inf"), True, "30"):
        with pytest.raises(InputError):
            fps_fraction(fps)
    with pytest.raises(InputError, match="codec"):
        open_video_writer(tmp_path / "v.mp4", 10, (64, 48), "xvid")
    for size in [(0, 48), (64.5, 48), (64,)]:
        with pytest.raises(InputError):
            open_video_writer(tmp_path / "v.mp4", 10, size, "mp4v")
    writer = open_video_writer(tmp_path / "v.mp4", 10, (64, 48), "mp4v")
    with pytest.raises(InputError, match="uint8"):
        writer.write(np.zeros((48, 64, 3), np.float32))
    writer.close()


@needs_av
def test_h264_refuses_a_suffix_it_cannot_write_and_auto_then_uses_mp4v(tmp_path):
    with pytest.raises(InputError, match=r"\.mp4"):
        resolve_codec(tmp_path / "v.avi", "h264")
    assert resolve_codec(tmp_path / "v.avi") == "mp4v" and resolve_codec(tmp_path / "v.mp4") == "h264"


@pytest.fixture
def no_av(monkeypatch) -> Iterator[None]:
    """``import av`` fails (a ``None`` entry in ``sys.modules`` makes every import of it raise)."""
    monkeypatch.setitem(sys.modules, "av", None)
    yield


def test_without_av_auto_falls_back_to_mp4v_and_h264_names_the_extra(tmp_path, no_av):
    assert write(tmp_path / "v.mp4", [frame_k(k) for k in range(3)], "auto") == "mp4v"
    assert len(read_all(tmp_path / "v.mp4")) == 3
    with pytest.raises(MissingDependencyError, match=r"robosight\[video\]"):
        open_video_writer(tmp_path / "w.mp4", 10, (64, 48), "h264")
    with pytest.raises(MissingDependencyError, match=r"robosight\[video\]"):
        VideoSink(tmp_path / "w.mp4", 10, codec="h264")  # refused when made, before any frame
    assert VideoSink(tmp_path / "w.mp4", 10).codec == "mp4v"


@needs_av
def test_video_sink_writes_h264_by_default_and_still_takes_a_fourcc(tmp_path):
    import av

    sink = VideoSink(tmp_path / "v.mp4", 10.0)
    old = VideoSink(tmp_path / "old.mp4", 10.0, None, "mp4v")
    assert sink.codec == "h264" and old.codec == "mp4v"
    for k in range(5):
        for s in (sink, old):
            s.write(Frame(frame_k(k), k / 10, k, None), Result())
    sink.close()
    old.close()
    with av.open(str(tmp_path / "v.mp4")) as c:
        assert c.streams.video[0].codec_context.name == "h264"
    with av.open(str(tmp_path / "old.mp4")) as c:
        assert c.streams.video[0].codec_context.name == "mpeg4"
    assert len(read_all(tmp_path / "v.mp4")) == 5 and sorted(p.name for p in tmp_path.iterdir()) == ["old.mp4", "v.mp4"]
    with pytest.raises(InputError, match="fourcc"):
        VideoSink(tmp_path / "x.mp4", 10.0, None, "XVID")


EXIT_SCRIPT = """
import sys
import numpy as np
from robosight.io.video_writer import open_video_writer
done = open_video_writer(sys.argv[1] + "/closed.mp4", 25, (320, 240), "h264")
left = open_video_writer(sys.argv[1] + "/left_open.mp4", 25, (320, 240), "h264")
for k in range(40):
    img = np.full((240, 320, 3), 5 * k, np.uint8)
    done.write(img)
    left.write(img)
done.close()
print("written", flush=True)
"""  # ends without closing `left`: the interpreter must still exit (no encoder thread keeps it alive)


@needs_av
def test_the_process_exits_after_writing_also_with_a_writer_left_open(tmp_path):
    proc = subprocess.run([sys.executable, "-c", EXIT_SCRIPT, str(tmp_path)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and "written" in proc.stdout, proc.stderr
    assert len(read_all(tmp_path / "closed.mp4")) == 40


# --- Chromium plays it -----------------------------------------------------------------------------

PATCH_BGR = [(40, 40, 220), (40, 200, 40), (220, 60, 30), (128, 128, 128)]  # TL, TR, BL, BR quadrants


def patches(w: int, h: int) -> np.ndarray:
    img = np.zeros((h, w, 3), np.uint8)
    for k, bgr in enumerate(PATCH_BGR):
        row, col = divmod(k, 2)
        img[row * h // 2 : (row + 1) * h // 2, col * w // 2 : (col + 1) * w // 2] = bgr
    return img


PLAY_JS = """(async (src) => {
  const probe = document.createElement('video').canPlayType('video/mp4; codecs="avc1.42C01E"');
  const v = document.createElement('video');
  v.muted = true; v.preload = 'auto';
  const loaded = new Promise((ok, fail) => {
    v.onloadeddata = ok;
    v.onerror = () => fail(new Error('video error ' + (v.error && v.error.code)));
    setTimeout(() => fail(new Error('no loadeddata within 20 s')), 20000);
  });
  v.src = src;
  await loaded;
  const w = v.videoWidth, h = v.videoHeight;
  const c = document.createElement('canvas'); c.width = w; c.height = h;
  const g = c.getContext('2d'); g.drawImage(v, 0, 0);
  const px = (x, y) => Array.from(g.getImageData(x, y, 1, 1).data.slice(0, 3));
  return {probe, w, h, rgb: [px(w / 4, h / 4), px(3 * w / 4, h / 4), px(w / 4, 3 * h / 4), px(3 * w / 4, 3 * h / 4)]};
})"""


class QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:
        pass


@pytest.fixture
def served(tmp_path) -> Iterator[tuple[Path, str]]:
    """A folder served over http on 127.0.0.1 (an ephemeral port), and its base URL."""
    root = tmp_path / "www"
    root.mkdir()
    (root / "index.html").write_text("<!doctype html><title>video test</title>\n")
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                             functools.partial(QuietHandler, directory=str(root)))
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True)
    thread.start()
    try:
        yield root, f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)


@needs_av
def test_headless_chromium_plays_the_h264_file_with_the_written_colours(tmp_path, served):
    pytest.importorskip("websocket", reason="websocket-client not installed (test extra)")
    from browser import CHROMIUM, browser, evaluate

    if CHROMIUM is None:
        pytest.skip("no chromium on PATH")
    root, base = served
    # 1280x720: a size Chromium decodes as BT.709 unless the stream says otherwise; the writer's BT.601
    # tags must make it use the matrix the frames were converted with.
    w, h = 1280, 720
    write(root / "patches.mp4", [patches(w, h)] * 3, "h264", fps=30.0)
    with browser(tmp_path / "profile") as cdp:
        cdp.call("Page.navigate", url=f"{base}/index.html")
        evaluate(cdp, "new Promise(ok => document.readyState === 'complete' ? ok() : onload = ok)",
                 await_promise=True)
        got = evaluate(cdp, f"{PLAY_JS}('patches.mp4')", await_promise=True)
    assert got["probe"] in ("probably", "maybe"), got
    assert (got["w"], got["h"]) == (w, h)
    for bgr, rgb in zip(PATCH_BGR, got["rgb"]):
        assert np.abs(np.array(rgb) - np.array(bgr[::-1])).max() <= 8, (bgr[::-1], rgb)
