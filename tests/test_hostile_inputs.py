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
    (d / "poses.csv").write_text("x,y,z\n1,2\n")
    # Finished outputs of earlier runs: must survive every bad command byte for byte.
    for folder, names in {"prev_markers": ["poses.jsonl", "good_markers.png"], "prev_demo": ["poses.jsonl", "demo.mp4", "summary.md"],
                          "prev_detect": ["detections.jsonl"], "prev_calib": ["cam_report/report.md"]}.items():
        for name in names:
            p = d / folder / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(json.dumps({"previous": "good run", "file": name}) + "\n")
    save_camera(cam, d / "prev_calib" / "cam.yaml")
    (d / "prev_sheet.pdf").write_bytes(b"%PDF-1.4 previous good sheet\n")
    (d / "prev_table.md").write_text("previous table\n")
    return d


def _replace_matrix_entry(text: str, index: int, value: str) -> str:
    """The OpenCV YAML camera text with entry ``index`` of camera_matrix's data replaced."""
    head, tail = text.split("camera_matrix", 1)
    start = tail.index("[") + 1
    end = tail.index("]")
    data = [v.strip() for v in tail[start:end].split(",")]
    data[index] = value
    return head + "camera_matrix" + tail[:start] + ", ".join(data) + tail[end:]


def _cases() -> list[tuple[str, list[str]]]:
    """(id, argv with {ws} placeholders)."""
    cases: list[tuple[str, list[str]]] = []

    def add(name: str, *argv: str) -> None:
        cases.append((name, list(argv)))

    md = ["markers", "detect"]
    for src in ["missing.png", "empty", "text", "truncated", "deep", "fifo", "empty.mp4", "garbage.mp4"]:
        add(f"markers-detect-input-{src}", *md, f"{{ws}}/{src}", "--out", "{ws}/o_md", "--no-progress")
    for v in BAD_NUMBERS + ["1e309", "100001"]:
        add(f"markers-detect-length-{v or 'empty'}", *md, "{ws}/good.png", "--camera", "{ws}/cam.yaml", "--length-mm", v,
            "--out", "{ws}/o_md", "--no-progress")
    for cam in ["missing.yaml", "cams/empty.yaml", "cams/binary.yaml", "cams/list.yaml", "cams/nested.json",
                "cams/truncated.yaml", "cams/cx.yaml", "cams/fx_nan.yaml", "cams/fx_zero.yaml", "cams/other_size.yaml",
                "images"]:
        add(f"markers-detect-camera-{cam}", *md, "{ws}/good.png", "--camera", f"{{ws}}/{cam}", "--length-mm", "50",
            "--out", "{ws}/o_md", "--no-progress")
    add("markers-detect-camera-without-length", *md, "{ws}/good.png", "--camera", "{ws}/cam.yaml", "--out", "{ws}/o_md")
    add("markers-detect-length-without-camera", *md, "{ws}/good.png", "--length-mm", "50", "--out", "{ws}/o_md")
    for dic in ["7x7_9999", "missing.yml", "", "apriltag"]:
        add(f"markers-detect-dict-{dic or 'empty'}", *md, "{ws}/good.png", "--dict", dic, "--out", "{ws}/o_md")
    add("markers-detect-out-is-a-file", *md, "{ws}/good.png", "--out", "{ws}/good.jpg")
    add("markers-detect-previous-results", *md, "{ws}/images", "--out", "{ws}/prev_markers", "--no-progress")
    add("markers-detect-body-bad", *md, "{ws}/good.png", "--camera", "{ws}/cam.yaml", "--length-mm", "50",
        "--body", "{ws}/body_bad.yaml", "--out", "{ws}/o_md")
    add("markers-detect-body-without-camera", *md, "{ws}/good.png", "--body", "{ws}/body_bad.yaml", "--out", "{ws}/o_md")

    mg = ["markers", "generate"]
    for v in BAD_NUMBERS:
        add(f"markers-generate-length-{v or 'empty'}", *mg, "--out", "{ws}/o_sheet.pdf", "--length-mm", v)
    for ids in ["a-b", "-5", "99999", "3-1", "", "0-100000000"]:
        add(f"markers-generate-ids-{ids or 'empty'}", *mg, "--out", "{ws}/o_sheet.pdf", "--ids", ids)
    for page in ["A9", "0x0", "-5x10", "nanxnan", "x", "1e9x1e9"]:
        add(f"markers-generate-page-{page}", *mg, "--out", "{ws}/o_sheet.pdf", "--page", page)
    for dpi in ["0", "-1", "nan", "inf", "1e9"]:
        add(f"markers-generate-dpi-{dpi}", *mg, "--out", "{ws}/o_sheet.png", "--dpi", dpi)
    add("markers-generate-layout-bad", *mg, "--out", "{ws}/o_sheet.pdf", "--layout", "spiral")
    add("markers-generate-suffix-bad", *mg, "--out", "{ws}/o_sheet.txt")
    add("markers-generate-grid-missing-cols", *mg, "--out", "{ws}/o_sheet.pdf", "--layout", "grid")
    add("markers-generate-previous-sheet", *mg, "--out", "{ws}/prev_sheet.pdf")
    add("markers-generate-out-is-a-folder", *mg, "--out", "{ws}/images")

    for flag, values in {"--duration": BAD_NUMBERS + ["601"], "--fps": BAD_NUMBERS + ["241"], "--seed": ["-1", "1.5", "abc", "1e30"]}.items():
        for v in values:
            add(f"demo{flag}-{v or 'empty'}", "demo", "--out", "{ws}/o_demo", flag, v, "--no-progress")
    add("demo-corners-bad", "demo", "--out", "{ws}/o_demo", "--corners", "magic", "--duration", "0.2", "--no-progress")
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
    add("detect-input-text", "detect", "{ws}/text", "--model", "hog", "--out", "{ws}/o_det", "--no-progress")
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
    for v in BAD_COUNTS:
        add(f"calibrate-max-views-{v}", *cal, "--square-mm", "25", "--max-views", v)
        add(f"calibrate-every-{v}", *cal, "--square-mm", "25", "--every", v)
    for v in ["7", "0", "-4"]:
        add(f"calibrate-dist-terms-{v}", *cal, "--square-mm", "25", "--dist-terms", v)
    add("calibrate-flavour-bad", *cal, "--square-mm", "25", "--flavour", "xml")
    add("calibrate-model-bad", *cal, "--square-mm", "25", "--model", "omni")
    add("calibrate-input-missing", "calibrate", "{ws}/missing", "--out", "{ws}/o_cal/cam.yaml", "--square-mm", "25")
    add("calibrate-no-pattern", *cal, "--square-mm", "25")
    add("calibrate-previous-camera", "calibrate", "{ws}/images", "--out", "{ws}/prev_calib/cam.yaml", "--square-mm", "25")
    add("calibrate-report-is-a-file", *cal, "--square-mm", "25", "--report", "{ws}/good.png")
    add("calibrate-camera-index-missing", "calibrate", "camera:57", "--out", "{ws}/o_cal/cam.yaml", "--square-mm", "25")

    und = ["undistort", "{ws}/images", "--out", "{ws}/o_und"]
    for cam in ["missing.yaml", "cams/empty.yaml", "cams/nested.json", "cams/cx.yaml", "cams/other_size.yaml"]:
        add(f"undistort-camera-{cam}", *und, "--camera", f"{{ws}}/{cam}")
    add("undistort-input-text", "undistort", "{ws}/text", "--camera", "{ws}/cam.yaml", "--out", "{ws}/o_und")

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
    assert len(CASES) >= 200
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
