"""Hostile but realistic input to every command, through the CLI's entry point.

Each case asserts what the project promises for bad input: a non-zero exit, exactly one line on stderr,
no traceback, and every file that existed before the command byte-identical afterwards (previous good
results included: the workspace holds finished outputs of earlier runs). The cases are a table: a
command template and the bad values put into it.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.camera import save_camera
from robosight.cli import main
from robosight.geometry import Transform
from robosight.robot import data_path
from robosight.synth import Imaging, Placement, Renderer, marker_target
from robosight.synth.scenes import cluttered_background, demo_camera, facing_rotation

BAD_NUMBERS = ["0", "-1", "nan", "inf", "-inf", "1e-300", "1e300", "abc", ""]

# (text in desktop_4dof.yaml, its replacement): one defect per arm file.
ARM_EDITS = {
    "d_1e300": ("  d: 0.1\n", "  d: 1e300\n"),
    "d_nan": ("  d: 0.1\n", "  d: .nan\n"),
    "a_inf": ("  a: 0.14\n", "  a: .inf\n"),
    "alpha_text": ("  alpha: 0.0\n", "  alpha: ninety\n"),
    "no_links": ("links:", "linkz:"),
    "xyz_short": ("xyz_m: [0.06, 0.07, 0.0]", "xyz_m: [0.06, 0.07]"),
    "rpy_nan": ("rpy_deg: [0.0, 90.0, 0.0]", "rpy_deg: [0.0, .nan, 0.0]"),
    "id_negative": ("- id: 0\n", "- id: -3\n"),
    "id_text": ("- id: 1\n", "- id: one\n"),
    "xyz_huge": ("xyz_m: [0.11, 0.0, -0.03]", "xyz_m: [1e300, 0.0, -0.03]"),
}
_SEQINFO = "[Sequence]\nname=SEQ-01\nimDir=img1\nframeRate=10\nseqLength=2\nimWidth=640\nimHeight=480\nimExt=.jpg\n"
_GT = "1,1,10,10,20,40,1,1,1\n2,1,11,10,20,40,1,1,1\n"
MOT_CASES = {
    "gt_text": (_SEQINFO, "1,1,10,x,20,40,1,1,1\n"),
    "gt_nan": (_SEQINFO, "1,1,10,nan,20,40,1,1,1\n"),
    "gt_frame0": (_SEQINFO, "0,1,10,10,20,40,1,1,1\n"),
    "gt_ragged": (_SEQINFO, "1,1,10,10\n"),
    "gt_empty": (_SEQINFO, ""),
    "gt_negative_size": (_SEQINFO, "1,1,10,10,-20,40,1,1,1\n"),
    "seqinfo_missing_key": ("[Sequence]\nname=SEQ-01\n", _GT),
    "seqinfo_not_ini": ("this is not ini", _GT),
    "seqinfo_length_nan": (_SEQINFO.replace("seqLength=2", "seqLength=nan"), _GT),
    "seqinfo_name_differs": (_SEQINFO.replace("name=SEQ-01", "name=OTHER"), _GT),
}
BAD_COUNTS = ["0", "-1", "1.5", "abc", "nan"]


@pytest.fixture(scope="module")
def ws(tmp_path_factory) -> Path:
    """The workspace: good inputs, bad inputs, and the finished outputs of earlier runs."""
    d = tmp_path_factory.mktemp("hostile")
    cam = demo_camera()
    save_camera(cam, d / "cam.yaml")
    res = Renderer(cam).render([Placement(marker_target("6x6_250", 7, 0.05),
                                          Transform.from_rt(facing_rotation(np.array([0.0, 0.0, 0.5])), [0.0, 0.0, 0.5]))],
                               cluttered_background(cam.size), Imaging(noise_sigma=2.0), np.random.default_rng(0))
    (d / "images").mkdir()
    cv2.imwrite(str(d / "images" / "good.png"), res.image)
    cv2.imwrite(str(d / "good.png"), res.image)
    ok, jpg = cv2.imencode(".jpg", res.image)
    (d / "good.jpg").write_bytes(jpg.tobytes())
    writer = cv2.VideoWriter(str(d / "good.mp4"), cv2.VideoWriter.fourcc(*"mp4v"), 10.0, cam.size)
    for _ in range(3):
        writer.write(res.image)
    writer.release()
    # Bad inputs.
    (d / "empty").mkdir()
    (d / "text").mkdir()
    (d / "text" / "notes.jpg").write_text("not an image")
    (d / "truncated").mkdir()
    (d / "truncated" / "cut.jpg").write_bytes(jpg.tobytes()[: len(jpg) // 2])
    (d / "deep").mkdir()
    cv2.imwrite(str(d / "deep" / "sixteen.png"), (res.image[..., 0].astype(np.uint16) * 257))
    (d / "fifo").mkdir()
    os.mkfifo(d / "fifo" / "b.jpg")
    (d / "empty.mp4").write_bytes(b"")
    (d / "garbage.mp4").write_bytes(os.urandom(4096))
    (d / "small.png").write_bytes(cv2.imencode(".png", cv2.resize(res.image, (320, 240)))[1].tobytes())
    # Bad camera files.
    good = (d / "cam.yaml").read_text()
    cams = d / "cams"
    cams.mkdir()
    (cams / "empty.yaml").write_text("")
    (cams / "binary.yaml").write_bytes(os.urandom(300))
    (cams / "list.yaml").write_text("- 1\n- 2\n")
    (cams / "nested.json").write_text("[" * 100000 + "]" * 100000)
    (cams / "truncated.yaml").write_text(good[:300])
    (cams / "cx.yaml").write_text(_replace_matrix_entry(good, 2, "-5000."))
    (cams / "fx_nan.yaml").write_text(_replace_matrix_entry(good, 0, ".nan"))
    (cams / "fx_zero.yaml").write_text(_replace_matrix_entry(good, 0, "0."))
    (cams / "other_size.yaml").write_text(good.replace("image_width: 640", "image_width: 1280"))
    # Bad robot, body and pose files.
    arm = data_path("desktop_4dof").read_text()
    (d / "arm_bad_d.yaml").write_text(arm.replace("d: ", "d: 1e300 #", 1))
    (d / "arm_garbage.yaml").write_text("{{{{ not yaml")
    (d / "body_bad.yaml").write_text("format: robosight.body\nmarkers: 3\n")
    arms = d / "arms"
    arms.mkdir()
    for name, (old, new) in ARM_EDITS.items():
        assert old in arm, old
        (arms / f"{name}.yaml").write_text(arm.replace(old, new, 1))
    (arms / "empty.yaml").write_text("")
    (arms / "binary.yaml").write_bytes(os.urandom(500))
    (arms / "nested.yaml").write_text("a: " + "[" * 5000 + "]" * 5000 + "\n")
    bodies = d / "bodies"
    bodies.mkdir()
    (bodies / "empty.yaml").write_text("")
    (bodies / "list.yaml").write_text("- 1\n")
    (bodies / "nested.yaml").write_text("markers: " + "[" * 5000 + "]" * 5000 + "\n")
    (bodies / "binary.yaml").write_bytes(os.urandom(300))
    # MOT folders, each with one defect.
    for name, (seqinfo, gt) in MOT_CASES.items():
        seq = d / "mot" / name / "SEQ-01"
        (seq / "gt").mkdir(parents=True)
        (seq / "det").mkdir()
        (seq / "seqinfo.ini").write_text(seqinfo)
        (seq / "gt" / "gt.txt").write_text(gt)
        (seq / "det" / "det.txt").write_text("1,-1,10,10,20,40,0.9,-1,-1,-1\n2,-1,11,10,20,40,0.9,-1,-1,-1\n")
    (d / "poses.csv").write_text("x,y,z\n1,2\n")
    # Found by a fuzz of every command: a PNG whose header claims more pixels than OpenCV decodes, one
    # claiming a 0 x 0 image, absurd distortion, a dictionary file of random bytes, records that are not
    # standard JSON, a record file that is a FIFO.
    for name, (w, h) in {"huge": (60000, 60000), "zerodim": (0, 0)}.items():
        (d / "pngs").mkdir(exist_ok=True)
        (d / "pngs" / f"{name}.png").write_bytes(_png_header_only(w, h))
    head, tail = good.split("distortion_coefficients: !!opencv-matrix", 1)
    start = tail.index("data: [") + len("data: [")
    first_end = tail.index(",", start)
    (cams / "dist_huge.yaml").write_text(head + "distortion_coefficients: !!opencv-matrix" + tail[:start] + " 1e300"
                                         + tail[first_end:])
    (d / "random_dict.yml").write_bytes(os.urandom(400))
    header = json.dumps({"header": {"format": "robosight.poses", "format_version": 2}})
    (d / "rec_nan.jsonl").write_text(header + '\n{"t": NaN, "index": 0, "markers": []}\n')
    (d / "rec_hugeint.jsonl").write_text(header + '\n{"t": 0.0, "index": ' + "9" * 5000 + ', "markers": []}\n')
    os.mkfifo(d / "fifo" / "records.jsonl")
    # Finished outputs of earlier runs: must survive every bad command byte for byte.
    for folder, names in {"prev_markers": ["poses.jsonl", "good_markers.png"],
                          "prev_demo": ["poses.jsonl", "demo.mp4", "summary.md"], "prev_detect": ["detections.jsonl"],
                          "prev_calib": ["cam_report/report.md"], "prev_und": ["good_undistorted.png"],
                          "prev_track": ["tracks.jsonl", "good_tracks.mp4"], "prev_arm": ["arm.jsonl", "good_arm.mp4"],
                          "prev_armdemo": ["arm.jsonl", "arm.mp4", "summary.md"]}.items():
        for name in names:
            p = d / folder / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(json.dumps({"previous": "good run", "file": name}) + "\n")
    save_camera(cam, d / "prev_calib" / "cam.yaml")
    (d / "prev_sheet.pdf").write_bytes(b"%PDF-1.4 previous good sheet\n")
    (d / "prev_table.md").write_text("previous table\n")
    return d


def _png_header_only(width: int, height: int) -> bytes:
    """A complete PNG (signature, IHDR, one IDAT, IEND, valid CRCs) whose header claims ``width`` x
    ``height`` 8-bit grey pixels; the image data is a single empty zlib stream."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b"")


def _replace_matrix_entry(text: str, index: int, value: str) -> str:
    """The OpenCV YAML camera text with entry ``index`` of camera_matrix's data replaced."""
    head, tail = text.split("camera_matrix", 1)
    start = tail.index("[") + 1
    end = tail.index("]")
    data = [v.strip() for v in tail[start:end].split(",")]
    data[index] = value
    return head + "camera_matrix" + tail[:start] + ", ".join(data) + tail[end:]


def _cases() -> list[tuple[str, list[str]]]:  # noqa: C901
    """(id, argv with {ws} placeholders)."""
    cases: list[tuple[str, list[str]]] = []

    def add(name: str, *argv: str) -> None:
        cases.append((name, list(argv)))

    md = ["markers", "detect"]
    for src in ["missing.png", "empty", "text", "truncated", "deep", "fifo", "empty.mp4", "garbage.mp4"]:
        add(f"markers-detect-input-{src}", *md, f"{{ws}}/{src}", "--out", "{ws}/o_md", "--no-progress")
    for v in BAD_NUMBERS + ["1e309", "100001"]:
        add(f"markers-detect-length-{v or 'empty'}", *md, "{ws}/good.png", "--camera", "{ws}/cam.yaml", "--marker-mm", v,
            "--out", "{ws}/o_md", "--no-progress")
    for cam in ["missing.yaml", "cams/empty.yaml", "cams/binary.yaml", "cams/list.yaml", "cams/nested.json",
                "cams/truncated.yaml", "cams/cx.yaml", "cams/fx_nan.yaml", "cams/fx_zero.yaml", "cams/other_size.yaml",
                "images"]:
        add(f"markers-detect-camera-{cam}", *md, "{ws}/good.png", "--camera", f"{{ws}}/{cam}", "--marker-mm", "50",
            "--out", "{ws}/o_md", "--no-progress")
    add("markers-detect-camera-without-length", *md, "{ws}/good.png", "--camera", "{ws}/cam.yaml", "--out", "{ws}/o_md")
    add("markers-detect-length-without-camera", *md, "{ws}/good.png", "--marker-mm", "50", "--out", "{ws}/o_md")
    for dic in ["7x7_9999", "missing.yml", "", "apriltag"]:
        add(f"markers-detect-dict-{dic or 'empty'}", *md, "{ws}/good.png", "--dict", dic, "--out", "{ws}/o_md")
    add("markers-detect-out-is-a-file", *md, "{ws}/good.png", "--out", "{ws}/good.jpg")
    add("markers-detect-previous-results", *md, "{ws}/images", "--out", "{ws}/prev_markers", "--no-progress")
    add("markers-detect-body-bad", *md, "{ws}/good.png", "--camera", "{ws}/cam.yaml", "--marker-mm", "50",
        "--body", "{ws}/body_bad.yaml", "--out", "{ws}/o_md")
    add("markers-detect-body-without-camera", *md, "{ws}/good.png", "--body", "{ws}/body_bad.yaml", "--out", "{ws}/o_md")

    mg = ["markers", "generate"]
    for v in BAD_NUMBERS:
        add(f"markers-generate-length-{v or 'empty'}", *mg, "--out", "{ws}/o_sheet.pdf", "--marker-mm", v)
    for ids in ["a-b", "-5", "99999", "3-1", "", "0-100000000"]:
        add(f"markers-generate-ids-{ids or 'empty'}", *mg, "--out", "{ws}/o_sheet.pdf", "--ids", ids)
    for page in ["A9", "0x0", "-5x10", "nanxnan", "x", "1e9x1e9"]:
        add(f"markers-generate-page-{page}", *mg, "--out", "{ws}/o_sheet.pdf", "--page", page)
    for dpi in ["0", "-1", "nan", "inf", "1e9"]:
        add(f"markers-generate-dpi-{dpi}", *mg, "--out", "{ws}/o_sheet.png", "--dpi", dpi)
    for v in ["-1", "nan", "inf", "1e300", "abc"]:
        add(f"markers-generate-margin-{v}", *mg, "--out", "{ws}/o_sheet.pdf", "--margin-mm", v)
    add("markers-generate-layout-bad", *mg, "--out", "{ws}/o_sheet.pdf", "--layout", "spiral")
    add("markers-generate-suffix-bad", *mg, "--out", "{ws}/o_sheet.txt")
    add("markers-generate-grid-missing-cols", *mg, "--out", "{ws}/o_sheet.pdf", "--layout", "grid")
    add("markers-generate-previous-sheet", *mg, "--out", "{ws}/prev_sheet.pdf")
    add("markers-generate-out-is-a-folder", *mg, "--out", "{ws}/images")

    for flag, values in {"--duration": BAD_NUMBERS + ["601"], "--fps": BAD_NUMBERS + ["241"], "--seed": ["-1", "1.5", "abc", "1e30"]}.items():
        for v in values:
            add(f"demo{flag}-{v or 'empty'}", "demo", "--out", "{ws}/o_demo", flag, v, "--no-progress")
    add("demo-corners-bad", "demo", "--out", "{ws}/o_demo", "--corner-refinement", "magic", "--duration", "0.2", "--no-progress")
    add("demo-previous-results", "demo", "--out", "{ws}/prev_demo", "--duration", "0.2", "--no-progress")
    add("demo-out-is-a-file", "demo", "--out", "{ws}/good.png", "--duration", "0.2", "--no-progress")

    det = ["detect", "{ws}/good.png", "--out", "{ws}/o_det", "--no-progress"]
    for model in ["missing.onnx", "{ws}/good.png", "color:", "color:chartreuse", "hog:x", "nonsense"]:
        add(f"detect-model-{model.replace('{ws}/', '')}", *det, "--model", model)
    for flag, values in {"--conf": ["nan", "-1", "2", "inf"], "--iou": ["nan", "-0.5", "1.5"], "--threads": ["0", "-2"],
                         "--imgsz": ["0", "-32", "abc"]}.items():
        for v in values:
            add(f"detect{flag}-{v}", *det, "--model", "hog", flag, v)
    for v in ["0", "-1", "nan", "inf"]:
        add(f"detect-depth-scale-{v}", *det, "--model", "hog", "--camera", "{ws}/cam.yaml", "--depth", "{ws}/images",
            "--depth-scale", v)
        add(f"detect-object-width-{v}", *det, "--model", "hog", "--camera", "{ws}/cam.yaml", "--object-width-m", v)
    add("detect-3d-without-camera", *det, "--model", "hog", "--object-width-m", "0.2")
    add("detect-input-missing", "detect", "{ws}/missing.png", "--model", "hog", "--out", "{ws}/o_det")
    add("detect-previous-results", "detect", "{ws}/images", "--model", "hog", "--out", "{ws}/prev_detect", "--no-progress")

    tr = ["track", "run", "{ws}/good.mp4", "--out", "{ws}/o_track", "--no-progress"]
    add("track-run-tracker-bad", *tr, "--model", "hog", "--tracker", "deepsort")
    add("track-run-trail-negative", *tr, "--model", "hog", "--trail", "-1")
    add("track-run-model-missing", *tr, "--model", "missing.onnx")
    add("track-run-conf-nan", *tr, "--model", "hog", "--conf", "nan")
    add("track-run-input-empty-video", "track", "run", "{ws}/empty.mp4", "--model", "hog", "--out", "{ws}/o_track")
    te = ["track", "eval"]
    add("track-eval-data-missing", *te, "--data", "{ws}/missing")
    add("track-eval-data-empty", *te, "--data", "{ws}/empty")
    add("track-eval-tracker-bad", *te, "--data", "{ws}/empty", "--tracker", "nope")
    add("track-eval-out-previous", *te, "--data", "{ws}/empty", "--out", "{ws}/prev_table.md")

    at = ["arm", "track", "{ws}/good.mp4", "--out", "{ws}/o_arm", "--no-progress"]
    add("arm-track-arm-missing", *at, "--arm", "{ws}/missing.yaml", "--camera", "{ws}/cam.yaml")
    add("arm-track-arm-garbage", *at, "--arm", "{ws}/arm_garbage.yaml", "--camera", "{ws}/cam.yaml")
    add("arm-track-arm-d-1e300", *at, "--arm", "{ws}/arm_bad_d.yaml", "--camera", "{ws}/cam.yaml")
    add("arm-track-camera-missing", *at, "--arm", str(data_path("desktop_4dof")), "--camera", "{ws}/missing.yaml")
    add("arm-track-method-bad", *at, "--arm", str(data_path("desktop_4dof")), "--camera", "{ws}/cam.yaml", "--method", "x")
    for v in ["70000", "-1"]:
        add(f"arm-track-tcp-{v}", *at, "--arm", str(data_path("desktop_4dof")), "--camera", "{ws}/cam.yaml", "--tcp", v)
    for v in ["0", "-3"]:
        add(f"arm-track-max-frames-{v}", *at, "--arm", str(data_path("desktop_4dof")), "--camera", "{ws}/cam.yaml",
            "--max-frames", v)
    for flag, values in {"--duration": ["0", "-1", "nan", "inf", "601"], "--fps": ["0", "nan", "121"],
                         "--method": ["magic"], "--seed": ["-1", "abc"]}.items():
        for v in values:
            add(f"arm-demo{flag}-{v}", "arm", "demo", "--out", "{ws}/o_armdemo", flag, v, "--no-progress", "--no-video")

    cal = ["calibrate", "{ws}/images", "--out", "{ws}/o_cal/cam.yaml"]
    add("calibrate-square-missing", *cal)
    for v in BAD_NUMBERS:
        add(f"calibrate-square-{v or 'empty'}", *cal, "--square-mm", v)
    add("calibrate-pattern-bad", *cal, "--square-mm", "25", "--pattern", "circles")
    add("calibrate-charuco-no-squares", *cal, "--square-mm", "25", "--pattern", "charuco")
    add("calibrate-charuco-bad-squares", *cal, "--square-mm", "25", "--pattern", "charuco", "--squares", "5by7",
        "--marker-mm", "15")
    for v in ["1", "0", "-2"]:
        add(f"calibrate-charuco-squares-x-{v}", *cal, "--square-mm", "25", "--pattern", "charuco", "--squares-x", v,
            "--squares-y", "7", "--marker-mm", "15")
    for v in BAD_COUNTS:
        add(f"calibrate-max-views-{v}", *cal, "--square-mm", "25", "--max-views", v)
        add(f"calibrate-every-{v}", *cal, "--square-mm", "25", "--every", v)
    for v in ["7", "0", "-4"]:
        add(f"calibrate-dist-terms-{v}", *cal, "--square-mm", "25", "--dist-terms", v)
    add("calibrate-flavour-bad", *cal, "--square-mm", "25", "--flavour", "xml")
    add("calibrate-model-bad", *cal, "--square-mm", "25", "--camera-model", "omni")
    add("calibrate-input-missing", "calibrate", "{ws}/missing", "--out", "{ws}/o_cal/cam.yaml", "--square-mm", "25")
    add("calibrate-no-pattern", *cal, "--square-mm", "25")
    add("calibrate-previous-camera", "calibrate", "{ws}/images", "--out", "{ws}/prev_calib/cam.yaml", "--square-mm", "25")
    add("calibrate-report-is-a-file", *cal, "--square-mm", "25", "--report", "{ws}/good.png")
    add("calibrate-camera-index-missing", "calibrate", "camera:57", "--out", "{ws}/o_cal/cam.yaml", "--square-mm", "25")

    und = ["undistort", "{ws}/images", "--out", "{ws}/o_und"]
    for cam in ["missing.yaml", "cams/empty.yaml", "cams/nested.json", "cams/cx.yaml", "cams/other_size.yaml"]:
        add(f"undistort-camera-{cam}", *und, "--camera", f"{{ws}}/{cam}")

    he = ["handeye", "--camera", "{ws}/cam.yaml", "--board", "{ws}/body_bad.yaml", "--out", "{ws}/o_he.yaml"]
    add("handeye-robot-missing", *he, "--robot", "{ws}/missing.csv", "--images", "{ws}/images")
    add("handeye-robot-ragged", *he, "--robot", "{ws}/poses.csv", "--images", "{ws}/images")
    add("handeye-images-not-a-folder", *he, "--robot", "{ws}/poses.csv", "--images", "{ws}/good.png")
    add("handeye-setup-bad", *he, "--robot", "{ws}/poses.csv", "--images", "{ws}/images", "--setup", "eye_on_head")

    tp = ["train", "prepare", "--images", "{ws}/images", "--out", "{ws}/o_train"]
    add("train-prepare-neither", *tp)
    add("train-prepare-both", *tp, "--voc", "{ws}/empty", "--coco", "{ws}/x.json")
    add("train-prepare-voc-missing", *tp, "--voc", "{ws}/missing")
    add("train-prepare-coco-garbage", *tp, "--coco", "{ws}/good.png")
    for v in ["nan", "-0.1", "1.5"]:
        add(f"train-prepare-val-fraction-{v}", *tp, "--voc", "{ws}/empty", "--val-fraction", v)

    bm = ["bench", "markers", "--no-tracking", "--no-ambiguity", "--no-crowd", "--no-video-speed", "--no-real-photos"]
    for v in BAD_COUNTS:
        add(f"bench-markers-views-{v}", *bm, "--views", v)
    for v in ["nan", "-0.5", "2"]:
        add(f"bench-markers-blur-share-{v}", *bm, "--views", "1", "--motion-blur-share", v)
    add("bench-markers-out-previous", *bm, "--views", "1", "--out", "{ws}/prev_table.md")
    add("bench-markers-out-folder", *bm, "--views", "1", "--out", "{ws}/images")
    add("bench-markers-only-unknown", *bm, "--views", "1", "--only", "nothing")
    add("bench-arm-duration-0", "bench", "arm", "--duration", "0")
    add("bench-arm-out-previous", "bench", "arm", "--duration", "0.5", "--out", "{ws}/prev_table.md")
    add("bench-track-scene-bad", "bench", "track", "--scenes", "atlantis", "--no-accuracy")
    add("bench-track-out-previous", "bench", "track", "--scenes", "10", "--frames", "5", "--out", "{ws}/prev_table.md")
    add("bench-detect-model-missing", "bench", "detect", "--model", "{ws}/missing.onnx", "--image", "{ws}/good.png")
    add("bench-detect-model-not-onnx", "bench", "detect", "--model", "{ws}/good.png", "--image", "{ws}/good.png")
    # Every bad input with every command that reads images or video.
    bad_inputs = ["missing.png", "empty", "text", "truncated", "deep", "fifo", "empty.mp4", "garbage.mp4"]
    for src in bad_inputs:
        add(f"detect-input-{src}", "detect", f"{{ws}}/{src}", "--model", "hog", "--out", "{ws}/o_det", "--no-progress")
        add(f"track-run-input-{src}", "track", "run", f"{{ws}}/{src}", "--model", "hog", "--out", "{ws}/o_track",
            "--no-progress")
        add(f"undistort-input-{src}", "undistort", f"{{ws}}/{src}", "--camera", "{ws}/cam.yaml", "--out", "{ws}/o_und")
        add(f"calibrate-input-{src}", "calibrate", f"{{ws}}/{src}", "--out", "{ws}/o_cal/cam.yaml", "--square-mm", "25")
        add(f"arm-track-input-{src}", "arm", "track", f"{{ws}}/{src}", "--arm", str(data_path("desktop_4dof")),
            "--camera", "{ws}/cam.yaml", "--out", "{ws}/o_arm", "--no-progress")
    # Every bad camera file with every command that reads one.
    bad_cams = ["missing.yaml", "cams/empty.yaml", "cams/binary.yaml", "cams/list.yaml", "cams/nested.json",
                "cams/truncated.yaml", "cams/cx.yaml", "cams/fx_nan.yaml", "cams/fx_zero.yaml", "cams/other_size.yaml",
                "images"]
    for cam in bad_cams:
        tag = cam.replace("cams/", "")
        add(f"detect-camera-{tag}", "detect", "{ws}/good.png", "--model", "hog", "--camera", f"{{ws}}/{cam}",
            "--object-width-m", "0.2", "--out", "{ws}/o_det", "--no-progress")
        add(f"arm-track-camera-{tag}", "arm", "track", "{ws}/good.mp4", "--arm", str(data_path("desktop_4dof")),
            "--camera", f"{{ws}}/{cam}", "--out", "{ws}/o_arm", "--no-progress")
        add(f"handeye-camera-{tag}", "handeye", "--camera", f"{{ws}}/{cam}", "--board", "{ws}/body_bad.yaml",
            "--robot", "{ws}/poses.csv", "--images", "{ws}/images", "--out", "{ws}/o_he.yaml")
        if cam not in ("missing.yaml", "cams/empty.yaml", "cams/nested.json", "cams/cx.yaml", "cams/other_size.yaml"):
            add(f"undistort-camera-{tag}", *und, "--camera", f"{{ws}}/{cam}")
    for name in list(ARM_EDITS) + ["empty", "binary", "nested"]:
        add(f"arm-track-arm-file-{name}", "arm", "track", "{ws}/good.mp4", "--arm", f"{{ws}}/arms/{name}.yaml",
            "--camera", "{ws}/cam.yaml", "--out", "{ws}/o_arm", "--no-progress")
    for name in ["empty", "list", "nested", "binary"]:
        add(f"markers-detect-body-{name}", *md, "{ws}/good.png", "--camera", "{ws}/cam.yaml", "--marker-mm", "50",
            "--body", f"{{ws}}/bodies/{name}.yaml", "--out", "{ws}/o_md")
        add(f"handeye-board-{name}", "handeye", "--camera", "{ws}/cam.yaml", "--board", f"{{ws}}/bodies/{name}.yaml",
            "--robot", "{ws}/poses.csv", "--images", "{ws}/images", "--out", "{ws}/o_he.yaml")
    for name in MOT_CASES:
        add(f"track-eval-mot-{name}", "track", "eval", "--data", f"{{ws}}/mot/{name}")
    for v in ["MOT99", "", "mot", "KITTI"]:
        add(f"track-eval-benchmark-{v or 'empty'}", "track", "eval", "--data", "{ws}/mot/gt_text", "--benchmark", v)
    for v in ["nan", "inf", "abc"]:
        add(f"track-eval-conf-{v}", "track", "eval", "--data", "{ws}/mot/gt_text", "--conf", v)
    # Numbers of the layouts of `markers generate`.
    for flag in ["--markers-x", "--markers-y"]:
        for v in BAD_COUNTS:
            add(f"markers-generate-grid{flag}-{v}", *mg, "--out", "{ws}/o_grid.pdf", "--layout", "grid", "--markers-x",
                "3", "--markers-y", "2", "--separation-mm", "10", flag, v)
    for flag in ["--squares-x", "--squares-y"]:
        for v in ["1", *BAD_COUNTS]:
            add(f"markers-generate-charuco{flag}-{v}", *mg, "--out", "{ws}/o_ch.pdf", "--layout", "charuco",
                "--squares-x", "5", "--squares-y", "7", "--square-mm", "20", "--marker-mm", "15", flag, v)
    for v in BAD_NUMBERS:
        add(f"markers-generate-grid-separation-{v or 'empty'}", *mg, "--out", "{ws}/o_grid.pdf", "--layout", "grid",
            "--markers-x", "3", "--markers-y", "2", "--separation-mm", v)
        add(f"markers-generate-charuco-square-{v or 'empty'}", *mg, "--out", "{ws}/o_ch.pdf", "--layout", "charuco",
            "--squares-x", "5", "--squares-y", "7", "--square-mm", v, "--marker-mm", "15")
        add(f"markers-generate-cube-{v or 'empty'}", *mg, "--out", "{ws}/o_cube.pdf", "--layout", "cube",
            "--ids", "0-5", "--cube-mm", v)
    for v in BAD_NUMBERS:
        add(f"calibrate-marker-mm-{v or 'empty'}", *cal, "--square-mm", "25", "--pattern", "charuco", "--squares-x",
            "5", "--squares-y", "7", "--marker-mm", v)
    for v in ["-3", "1.5", "abc", "nan"]:  # 0 is valid: no trail
        add(f"track-run-trail-{v}", *tr, "--model", "hog", "--trail", v)
        add(f"bench-markers-crowd-views-{v}", "bench", "markers", "--views", "1", "--no-tracking", "--no-ambiguity",
            "--no-video-speed", "--no-real-photos", "--crowd-views", v)
        add(f"bench-markers-video-frames-{v}", "bench", "markers", "--views", "1", "--no-tracking", "--no-ambiguity",
            "--no-crowd", "--no-real-photos", "--video-frames", v)
    # Outputs of earlier runs, for the commands not covered above.
    add("markers-generate-previous-png", *mg, "--out", "{ws}/good.png")
    add("undistort-previous-images", "undistort", "{ws}/images", "--camera", "{ws}/cam.yaml", "--out", "{ws}/prev_und")
    add("track-run-previous", "track", "run", "{ws}/good.mp4", "--model", "hog", "--out", "{ws}/prev_track",
        "--no-progress")
    add("arm-track-previous", "arm", "track", "{ws}/good.mp4", "--arm", str(data_path("desktop_4dof")), "--camera",
        "{ws}/cam.yaml", "--out", "{ws}/prev_arm", "--no-progress")
    add("arm-demo-previous", "arm", "demo", "--out", "{ws}/prev_armdemo", "--duration", "0.2", "--no-progress")
    add("bench-stream-out-previous", "bench", "joint-stream", "--messages", "10", "--stalled", "1", "--out",
        "{ws}/prev_table.md")
    for v in ["0", "-1", "abc"]:
        add(f"bench-stream-messages-{v}", "bench", "joint-stream", "--messages", v)
    add("arm-track-tcp-host-without-token", *at, "--arm", str(data_path("desktop_4dof")), "--camera", "{ws}/cam.yaml",
        "--tcp", "0", "--tcp-host", "0.0.0.0")
    # Found by a fuzz of every command (2026-12-24): each was a traceback, a hang or an exit 0.
    for name in ["huge", "zerodim"]:
        add(f"markers-detect-png-{name}", *md, f"{{ws}}/pngs/{name}.png", "--out", "{ws}/o_md", "--no-progress")
        add(f"detect-png-{name}", "detect", f"{{ws}}/pngs/{name}.png", "--model", "hog", "--out", "{ws}/o_det",
            "--no-progress")
    add("markers-detect-camera-dist-huge", *md, "{ws}/good.png", "--camera", "{ws}/cams/dist_huge.yaml",
        "--marker-mm", "50", "--out", "{ws}/o_md", "--no-progress")
    add("markers-detect-dict-random-bytes", *md, "{ws}/good.png", "--dict", "{ws}/random_dict.yml", "--out", "{ws}/o_md")
    for name in ["rec_nan.jsonl", "rec_hugeint.jsonl", "fifo/records.jsonl"]:
        add(f"records-validate-{name.replace('/', '-')}", "records", "validate", f"{{ws}}/{name}")
    add("calibrate-cols-huge", *cal, "--square-mm", "25", "--cols", "99999999999999999999999")
    add("markers-generate-charuco-squares-huge", *mg, "--out", "{ws}/o_ch.pdf", "--layout", "charuco", "--squares-x",
        "5", "--squares-y", "99999999999999999999999", "--square-mm", "20", "--marker-mm", "15")
    add("track-run-trail-huge", *tr, "--model", "hog", "--trail", "99999999999999999999999")
    add("track-run-max-frames-huge", *tr, "--model", "hog", "--max-frames", "99999999999999999999999")
    add("track-eval-smooth-unknown", "track", "eval", "--data", "{ws}/mot/gt_text", "--smooth", "cubic")
    add("track-eval-sequences-none", "track", "eval", "--data", "{ws}/mot/gt_text", "--sequences", ",")
    add("detect-classes-none", "detect", "{ws}/good.png", "--model", "hog", "--classes", ",,", "--out", "{ws}/o_det")
    add("track-run-classes-none", *tr, "--model", "hog", "--classes", "")
    add("stream-serve-no-readable-frame", "stream", "serve", "{ws}/truncated", "--port", "0", "--fps", "0")
    add("bench-track-mot-dir-missing", "bench", "track", "--scenes", "mot15", "--mot-dir", "{ws}/missing")
    add("bench-detect-image-truncated", "bench", "detect", "--model", "{ws}/good.png", "--image",
        "{ws}/truncated/cut.jpg")
    add("unknown-command", "fly")
    add("unknown-option", "demo", "--warp-speed")
    return cases


CASES = _cases()


def _snapshot(root: Path) -> dict[str, str]:
    out = {}
    for p in root.rglob("*"):
        try:
            mode = p.lstat().st_mode
        except FileNotFoundError:
            continue
        if stat.S_ISREG(mode):
            out[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def test_the_table_is_large():
    assert len(CASES) >= 400
    assert len({name for name, _ in CASES}) == len(CASES)


@pytest.mark.parametrize("argv", [argv for _, argv in CASES], ids=[name for name, _ in CASES])
def test_bad_input_is_one_line_non_zero_and_destroys_nothing(ws, argv, capsys):
    before = _snapshot(ws)
    code = main([a.replace("{ws}", str(ws)) for a in argv])
    captured = capsys.readouterr()
    assert code != 0, captured.out + captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    after = _snapshot(ws)
    changed = [k for k in before if after.get(k) != before[k]]
    assert not changed, f"files changed or removed: {changed}"


def test_native_libraries_add_no_lines_to_the_one_line_error(ws):
    """capsys sees Python's stderr only; FFmpeg and libpng write to file descriptor 2 themselves. Through a
    real process, a corrupt video and a PNG with a 0 x 0 header still give exactly one stderr line."""
    import subprocess
    import sys

    for argv in (["undistort", f"{ws}/garbage.mp4", "--camera", f"{ws}/cam.yaml", "--out", f"{ws}/o_und"],
                 ["markers", "detect", f"{ws}/pngs/zerodim.png", "--out", f"{ws}/o_md", "--no-progress"]):
        env = {k: v for k, v in os.environ.items() if k != "OPENCV_FFMPEG_LOGLEVEL"}
        p = subprocess.run([sys.executable, "-c", "import sys; from robosight.cli import main; sys.exit(main(sys.argv[1:]))",
                            *argv], capture_output=True, text=True,
                           stdin=subprocess.DEVNULL, timeout=120, env=env)
        lines = [line for line in p.stderr.splitlines() if line.strip()]
        assert p.returncode in (1, 2) and len(lines) == 1 and lines[0].startswith("robosight: error:"), p.stderr

