"""ROS 2 messages between two Python processes over Cyclone DDS on loopback, and the robosight source
and sink on top. Every wait is bounded; nothing here asserts a duration."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import uuid

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from robosight.detect.detections import Detections  # noqa: E402
from robosight.frames import Frame, Result  # noqa: E402
from robosight.io.ros.dds import convert, idl  # noqa: E402
from robosight.io.ros.dds.publisher import DdsSink, Ros2Publisher  # noqa: E402
from robosight.io.ros.dds.subscriber import DdsImageSource, Ros2Subscriber  # noqa: E402

DOMAIN = 100 + os.getpid() % 100  # apart from other test runs on this host

# Ground truth, run by the publishing child and by this test alike.
SHARED = textwrap.dedent('''
    import numpy as np
    from robosight.detect.detections import Detections
    from robosight.io.ros.dds import convert, idl

    def gray_padded():
        gray = np.random.default_rng(3).integers(0, 256, (5, 7), dtype=np.uint8)
        rows = np.full((5, 9), 0xEE, np.uint8)  # step 9 > width 7: two padding bytes per row
        rows[:, :7] = gray
        return gray, rows.tobytes()

    def rgb():
        return np.random.default_rng(4).integers(0, 256, (4, 6, 3), dtype=np.uint8)

    def bgr(seed, h, w):
        return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)

    def image_messages():
        gray, padded = gray_padded()
        header = lambda t: idl.Header(convert.time_msg(t), "cam_ü")
        return [
            convert.image_msg(bgr(1, 48, 64), 100.0, "cam_ü"),
            idl.Image(header(100.5), 5, 7, "mono8", 0, 9, padded),
            idl.Image(header(101.25), 4, 6, "rgb8", 0, 18, rgb().tobytes()),
            idl.Image(header(101.5), 2, 2, "yuv422", 0, 4, bytes(8)),
            idl.Image(header(101.75), 10, 10, "bgr8", 0, 30, bytes(30)),
            convert.image_msg(bgr(2, 480, 640), 102.0, "cam_ü"),
        ]

    def detections(k):
        rng = np.random.default_rng(10 + k)
        n = (3, 1, 0)[k]
        x1y1 = rng.uniform(0, 300, (n, 2))
        xyxy = np.hstack([x1y1, x1y1 + rng.uniform(1, 100, (n, 2))])
        return Detections(xyxy=xyxy, confidence=rng.uniform(0, 1, n), class_id=rng.integers(0, 2, n),
                          tracker_id=np.arange(n) + 7 if k == 1 else None, class_names=("person", "cup"))
''')

CHILD = SHARED + textwrap.dedent('''
    import select, sys
    from robosight.io.ros.dds.publisher import Ros2Publisher

    domain, image_topic, det_topic = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    images = Ros2Publisher(image_topic, idl.Image, domain_id=domain)
    dets = Ros2Publisher(det_topic, idl.Detection2DArray, domain_id=domain)
    if not (images.wait_for_subscribers(1, 30.0) and dets.wait_for_subscribers(1, 30.0)):
        sys.exit(3)
    for msg in image_messages():
        images.publish(msg)
    for k in range(3):
        dets.publish(convert.detections_msg(detections(k), 200.0 + k, "cam_ü"))
    ok = images.wait_for_acks(20.0) and dets.wait_for_acks(20.0)
    print("sent" if ok else "not acknowledged", flush=True)
    select.select([sys.stdin], [], [], 60.0)  # stay matched until the parent has looked (bounded)
''')

truth: dict = {}
exec(SHARED, truth)  # noqa: S102 - our own ground-truth code, shared with the child


def _topic(name: str) -> str:
    return f"/robosight_test/{uuid.uuid4().hex[:8]}/{name}"


def _check_detections(msg, det: Detections, t: float) -> None:
    assert convert.seconds(msg.header.stamp) == t and msg.header.frame_id == "cam_ü"
    assert len(msg.detections) == len(det)
    xyxy = det.xyxy.astype(np.float64)
    for i, d in enumerate(msg.detections):
        x1, y1, x2, y2 = xyxy[i]
        assert (d.bbox.center.position.x, d.bbox.center.position.y) == ((x1 + x2) / 2, (y1 + y2) / 2)
        assert (d.bbox.size_x, d.bbox.size_y, d.bbox.center.theta) == (x2 - x1, y2 - y1, 0.0)
        assert [(r.hypothesis.class_id, r.hypothesis.score) for r in d.results] == \
            [(det.class_names[det.class_id[i]], float(det.confidence[i]))]
        assert d.id == ("" if det.tracker_id is None else str(det.tracker_id[i]))
    back = convert.detections_from_msg(msg, det.class_names)
    np.testing.assert_array_equal(back.xyxy, det.xyxy)
    np.testing.assert_array_equal(back.confidence, det.confidence)
    np.testing.assert_array_equal(back.class_id, det.class_id)
    if det.tracker_id is None or len(det) == 0:
        assert back.tracker_id is None
    else:
        np.testing.assert_array_equal(back.tracker_id, det.tracker_id)


def test_image_and_detections_between_two_processes():
    image_topic, det_topic = _topic("image"), _topic("detections")
    source = DdsImageSource(image_topic, domain_id=DOMAIN, idle_timeout_s=30.0, max_frames=6)
    dets = Ros2Subscriber(det_topic, idl.Detection2DArray, domain_id=DOMAIN)
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(DOMAIN), image_topic, det_topic],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        frames = list(source)
        received = [dets.receive(timeout_s=30.0) for _ in range(3)]
        writers = source.subscriber.matched_writers() + dets.matched_writers()
    finally:
        out, err = child.communicate("done\n", timeout=60)
        source.close()
        dets.close()
    assert child.returncode == 0 and out.strip() == "sent", err

    assert [f.t for f in frames] == [100.0, 100.5, 101.25, 101.5, 101.75, 102.0]
    assert [f.index for f in frames] == list(range(6))
    np.testing.assert_array_equal(frames[0].image, truth["bgr"](1, 48, 64))
    gray, _ = truth["gray_padded"]()
    np.testing.assert_array_equal(frames[1].image, np.repeat(gray[:, :, None], 3, axis=2))
    np.testing.assert_array_equal(frames[2].image, truth["rgb"]()[:, :, ::-1])
    assert frames[3].image is None and "yuv422" in frames[3].error
    assert frames[4].image is None and "too short" in frames[4].error
    np.testing.assert_array_equal(frames[5].image, truth["bgr"](2, 480, 640))
    assert source.bad_frames == 2 and sum(source.bad_reasons.values()) == 2

    for k, msg in enumerate(received):
        assert msg is not None
        _check_detections(msg, truth["detections"](k), 200.0 + k)
    # What the child's writers announced on the wire: ROS 2's topic and type names.
    assert ("rt" + image_topic, "sensor_msgs::msg::dds_::Image_") in writers
    assert ("rt" + det_topic, "vision_msgs::msg::dds_::Detection2DArray_") in writers


def test_dds_sink_publishes_images_and_detections():
    image_topic, det_topic = _topic("image"), _topic("detections")
    images = Ros2Subscriber(image_topic, idl.Image, domain_id=DOMAIN)
    dets = Ros2Subscriber(det_topic, idl.Detection2DArray, domain_id=DOMAIN)
    sink = DdsSink(image_topic, det_topic, frame_id="optical", domain_id=DOMAIN)
    try:
        assert sink.image.wait_for_subscribers(1, 10.0) and sink.detections.wait_for_subscribers(1, 10.0)
        img = truth["bgr"](5, 30, 40)
        det = truth["detections"](0)
        sink.write(Frame(None, 0.5, 0, error="unreadable"), Result())
        sink.write(Frame(img, 1.5, 1), Result(detections=det))
        sink.write(Frame(img[:, :, 0].copy(), 2.5, 2), Result())  # gray: mono8, no detections stage
        got_images = [images.receive(10.0), images.receive(10.0)]
        got_det = dets.receive(10.0)
    finally:
        sink.close()
        images.close()
        dets.close()
    assert (sink.count, sink.skipped) == (2, 1)
    assert [m.encoding for m in got_images] == ["bgr8", "mono8"]
    assert got_images[0].header.frame_id == "optical" and convert.seconds(got_images[0].header.stamp) == 1.5
    np.testing.assert_array_equal(convert.image_from_msg(got_images[0]), img)
    np.testing.assert_array_equal(convert.image_from_msg(got_images[1])[:, :, 0], img[:, :, 0])
    assert got_det.header.frame_id == "optical"
    got_det.header.frame_id = "cam_ü"  # the check below expects the ground truth's frame id
    _check_detections(got_det, det, 1.5)


def test_compressed_source_decodes_png_exactly_and_counts_a_corrupt_file():
    topic = _topic("compressed")
    source = DdsImageSource(topic, compressed=True, domain_id=DOMAIN, idle_timeout_s=10.0, max_frames=2)
    pub = Ros2Publisher(topic, idl.CompressedImage, domain_id=DOMAIN)
    img = truth["bgr"](6, 20, 30)
    try:
        assert pub.wait_for_subscribers(1, 10.0)
        pub.publish(convert.compressed_msg(img, 3.0, "cam", fmt="png"))
        pub.publish(idl.CompressedImage(idl.Header(convert.time_msg(4.0), "cam"), "jpeg", b"\xff\xd8not a jpeg"))
        frames = list(source)
    finally:
        pub.close()
        source.close()
    np.testing.assert_array_equal(frames[0].image, img)
    assert frames[1].image is None and "undecodable" in frames[1].error and frames[1].t == 4.0
    assert source.bad_frames == 1


def test_source_without_publisher_ends_after_its_idle_timeout():
    source = DdsImageSource(_topic("nobody"), domain_id=DOMAIN, idle_timeout_s=0.3)
    try:
        assert list(source) == []
    finally:
        source.close()


def test_importing_io_needs_no_cyclonedds_and_dds_names_say_which_extra():
    code = textwrap.dedent('''
        import sys
        sys.modules["cyclonedds"] = None  # as if not installed
        import robosight.io, robosight.io.ros.dds
        from robosight.errors import MissingDependencyError
        for make in (lambda: robosight.io.ros.dds.DdsImageSource("/camera/image"),
                     lambda: robosight.io.ros.dds.DdsSink(),
                     lambda: __import__("robosight.io.ros.dds.idl")):
            try:
                make()
            except MissingDependencyError as exc:
                print(exc)
    ''')
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 3 and all("pip install 'robosight[dds]'" in line and "cyclonedds" in line for line in lines)
