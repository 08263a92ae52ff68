"""`robosight track run`, `robosight track eval` and `robosight bench track` end to end through `main()`."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.cli import main
from robosight.synth.boxes import BoxScene

MOT15 = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "mot" / "MOT15-train"


def red_box_video(path: Path, n_frames: int = 30, hidden: tuple[int, range] | None = None) -> list[np.ndarray]:
    """A BoxScene render (textured background, slow camera pan) with its 3 objects painted pure red, as an
    MP4 (seed 0: the objects stay apart, so no two red blobs merge); returns the truth boxes per frame.
    ``hidden=(k, frames)`` leaves object ``k`` unpainted in those frames (the detector misses it)."""
    scene = BoxScene(3, n_frames, seed=0, boundary="bounce", speed_px=(2.0, 4.0), width_px=(40.0, 60.0),
                     height_px=(60.0, 90.0), camera_velocity_px=(1.0, 0.0))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), 15.0, (640, 480))
    assert writer.isOpened()
    truth = []
    for i in range(n_frames):
        f = scene.render_frame(i)
        img = f.image.copy()
        hsv = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2HSV), np.uint8)
        hsv[..., 1] = hsv[..., 1] // 4  # desaturate the background so only the objects are red
        img = np.asarray(cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR), np.uint8)
        boxes = np.round(f.xyxy).astype(int)
        for k, (x1, y1, x2, y2) in enumerate(boxes):
            if hidden is None or k != hidden[0] or i not in hidden[1]:
                img[y1:y2, x1:x2] = (0, 0, 230)
        truth.append(boxes.astype(float))
        writer.write(img)
    writer.release()
    return truth


def records(path: Path) -> tuple[dict, list[dict]]:
    lines = path.read_text().splitlines()
    return json.loads(lines[0])["header"], [json.loads(x) for x in lines[1:]]


def _iou(a, b):
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


@pytest.mark.parametrize("tracker", ["botsort", "bytetrack", "sort", "ocsort"])
def test_track_run_gives_each_object_one_stable_id(tmp_path, capsys, tracker):
    video = tmp_path / "boxes.mp4"
    truth = red_box_video(video)
    out = tmp_path / "out"
    code = main(["track", "run", str(video), "--model", "color:red", "--tracker", tracker, "--out", str(out),
                 "--trail", "10", "--no-progress"])
    assert code == 0
    header, recs = records(out / "tracks.jsonl")
    assert header["format"] == "robosight.detections" and header["tracker"] == tracker and header["cmc"] is (tracker != "ocsort")  # on where it exists
    assert len(recs) == 30
    ids_per_object: dict[int, set[int]] = {}
    tracked = 0
    for rec, boxes in zip(recs, truth):
        for obj in rec["objects"]:
            assert "tracker_id" in obj and obj["tracker_id"] >= 1
            ious = [_iou(obj["xyxy_px"], b) for b in boxes]
            k = int(np.argmax(ious))
            if ious[k] > 0.5:
                ids_per_object.setdefault(k, set()).add(obj["tracker_id"])
                tracked += 1
    assert len(ids_per_object) == 3
    assert all(len(v) == 1 for v in ids_per_object.values()), ids_per_object
    assert tracked >= 3 * 25  # tracked in (nearly) every frame
    assert (out / "boxes_tracks.mp4").stat().st_size > 0
    cap = cv2.VideoCapture(str(out / "boxes_tracks.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 30
    cap.release()
    assert "tracks 3" in capsys.readouterr().out


def _boxes_of(recs: list[dict], truth: list[np.ndarray], k: int) -> dict[int, dict]:
    """Frame index -> the record object matching truth object ``k`` (IoU > 0.5), where there is one."""
    found = {}
    for rec, boxes in zip(recs, truth):
        for obj in rec["objects"]:
            if _iou(obj["xyxy_px"], boxes[k]) > 0.5:
                found[rec["index"]] = obj
    return found


def test_track_run_offline_fills_the_frames_the_detector_missed(tmp_path, capsys):
    video = tmp_path / "boxes.mp4"
    gap = range(12, 16)
    truth = red_box_video(video, hidden=(0, gap))
    online, offline = tmp_path / "online", tmp_path / "offline"
    assert main(["track", "run", str(video), "--model", "color:red", "--out", str(online), "--no-progress"]) == 0
    assert main(["track", "run", str(video), "--model", "color:red", "--offline", "--smooth", "linear",
                 "--max-gap", "8", "--out", str(offline), "--no-progress"]) == 0
    _, on = records(online / "tracks.jsonl")
    header, off = records(offline / "tracks.jsonl")
    assert header["offline"] is True and header["max_gap"] == 8 and header["smooth"] == "linear" and header["link"] is True
    assert header["format_version"] == 2
    seen_on, seen_off = _boxes_of(on, truth, 0), _boxes_of(off, truth, 0)
    assert not set(gap) & set(seen_on)  # online: the hidden frames have no box of object 0
    assert set(gap) <= set(seen_off)  # offline: every one filled, on the true box (IoU > 0.5)
    assert all(seen_off[i]["interpolated"] for i in gap)
    assert not any(o["interpolated"] for i, o in seen_off.items() if i not in gap)
    assert len({o["tracker_id"] for o in seen_off.values()}) == 1  # one track through the gap
    assert len(off) == 30
    cap = cv2.VideoCapture(str(offline / "boxes_tracks.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 30
    cap.release()
    from robosight.io.records import read_records

    recs_read = list(read_records(offline / "tracks.jsonl"))  # valid against the schema
    assert len(recs_read) == 30 and sum(o.interpolated for r in recs_read for o in r.objects) >= len(gap)


def test_track_run_offline_refuses_a_live_camera(capsys):
    assert main(["track", "run", "camera:0", "--model", "color:red", "--offline", "--no-progress"]) == 2
    assert "offline tracking needs recorded data" in capsys.readouterr().err


def test_cmc_asked_of_a_tracker_without_it_is_one_clear_error(tmp_path, capsys):
    assert main(["track", "run", str(tmp_path / "none.mp4"), "--model", "color:red", "--tracker", "ocsort",
                 "--cmc", "--no-progress"]) == 2
    assert "ocsort has no camera-motion compensation" in capsys.readouterr().err


def test_track_run_without_cmc_gives_the_same_ids_on_a_still_camera(tmp_path):
    video = tmp_path / "boxes.mp4"
    red_box_video(video)
    ids = {}
    for flag in ("--cmc", "--no-cmc"):
        out = tmp_path / flag
        assert main(["track", "run", str(video), "--model", "color:red", flag, "--out", str(out), "--no-progress"]) == 0
        header, recs = records(out / "tracks.jsonl")
        assert header["cmc"] is (flag == "--cmc")
        ids[flag] = [sorted(o["tracker_id"] for o in r["objects"]) for r in recs]
    assert ids["--cmc"] == ids["--no-cmc"] and any(ids["--cmc"])


def test_track_run_on_images_with_cmc_writes_annotated_images(tmp_path):
    video = tmp_path / "boxes.mp4"
    red_box_video(video, 8)
    folder = tmp_path / "frames"
    folder.mkdir()
    cap = cv2.VideoCapture(str(video))
    for i in range(8):
        ok, img = cap.read()
        assert ok
        cv2.imwrite(str(folder / f"f{i:03d}.png"), img)
    cap.release()
    out = tmp_path / "out"
    assert main(["track", "run", str(folder), "--model", "color:red", "--cmc", "--out", str(out),
                 "--no-progress"]) == 0
    header, recs = records(out / "tracks.jsonl")
    assert header["cmc"] is True and len(recs) == 8
    assert sorted(p.name for p in out.glob("*_tracks.png")) == [f"f{i:03d}_tracks.png" for i in range(8)]
    ids = {o["tracker_id"] for r in recs for o in r["objects"]}
    assert len(ids) == 3


@pytest.mark.parametrize(
    "args, message",
    [
        (["track", "run", "missing.mp4", "--model", "color:red"], "input not found"),
        (["track", "run", "{video}", "--model", "color:red", "--tracker", "deepsort"], "--tracker must be one of"),
        (["track", "run", "{video}", "--model", "color:red", "--trail", "-1"], "--trail must be 0 to 100000 frames"),
        (["track", "run", "{video}", "--model", "weights.bin"], "is not an .onnx file"),
        (["track", "eval", "--data", "{tmp}/nowhere"], "does not exist"),
        (["track", "eval", "--data", "{tmp}", "--tracker", "kcf"], "--tracker must be one of"),
        (["track", "eval", "--data", "{tmp}", "--benchmark", "kitti"], "MOT15, MOT16, MOT17, MOT20"),
        (["track", "eval", "--data", "{tmp}"], "no MOTChallenge sequences in"),
        (["bench", "track", "--scenes", "mars"], "unknown scene"),
        (["bench", "track", "--scenes", "10", "--only", "deepsort"], "unknown tracker"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, message):
    video = tmp_path / "v.mp4"
    video.write_bytes(b"")
    argv = [a.format(video=video, tmp=tmp_path) for a in args]
    if argv[:2] == ["track", "eval"]:
        pytest.importorskip("trackeval")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("robosight: error:")
    assert message in err


def _without_wrote_line(stdout: str, out: Path) -> str:
    """What the command printed, less the "wrote <out>" line it may add after writing ``out``."""
    return "\n".join(line for line in stdout.strip().splitlines() if line != f"wrote {out}").strip()


def test_track_eval_on_tud_campus_prints_hota(capsys, tmp_path):
    pytest.importorskip("trackeval")
    if not (MOT15 / "TUD-Campus").is_dir():
        pytest.skip("MOT15-train not in ../shared/data/mot")
    out = tmp_path / "scores.txt"
    assert main(["track", "eval", "--data", str(MOT15), "--sequences", "TUD-Campus", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "HOTA" in text and "IDF1" in text and "TUD-Campus" in text and "COMBINED" in text
    row = next(line for line in text.splitlines() if line.startswith("TUD-Campus"))
    hota = float(row.split()[1])
    assert 30.0 < hota < 80.0
    assert _without_wrote_line(text, out) == out.read_text().strip()


def test_bench_track_cli_writes_markdown(tmp_path, capsys):
    out = tmp_path / "bench.md"
    code = main(["bench", "track", "--scenes", "10", "--frames", "40", "--repeats", "1", "--only",
                 "botsort,sort", "--out", str(out)])
    assert code == 0
    text = out.read_text()
    assert "| robosight BoT-SORT (default) |" in text and "| robosight SORT |" in text
    assert text.strip() == _without_wrote_line(capsys.readouterr().out, out)


def test_track_eval_offline_fills_gaps_and_scores_higher_on_real_data(tmp_path, capsys):
    if not (MOT15 / "TUD-Stadtmitte").is_dir():
        pytest.skip("MOT15-train not in ../shared/data/mot")

    def hota(args):
        assert main(["track", "eval", "--data", str(MOT15), "--sequences", "TUD-Campus,TUD-Stadtmitte", *args]) == 0
        line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("COMBINED"))
        return float(line.split()[1])

    online, offline = hota([]), hota(["--offline"])
    assert offline > online + 1.0  # gap interpolation + GSI on recorded data (2.7 HOTA here)


def test_track_eval_offline_links_tracks_broken_by_occlusion_on_real_data(capsys):
    # PETS09-S2L1: a static camera, people crossing behind each other and a lamp post for long stretches.
    if not (MOT15 / "PETS09-S2L1").is_dir():
        pytest.skip("MOT15-train not in ../shared/data/mot")

    def scores(args):
        assert main(["track", "eval", "--data", str(MOT15), "--sequences", "PETS09-S2L1", "--offline", *args]) == 0
        line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("COMBINED"))
        return float(line.split()[1]), int(line.split()[4])  # HOTA, IDSW

    (linked, linked_sw), (plain, plain_sw) = scores([]), scores(["--no-link"])
    assert linked > plain + 1.5  # +3.2 HOTA here
    assert linked_sw <= plain_sw
    assert main(["track", "eval", "--data", str(MOT15), "--offline", "--smooth", "spline"]) == 2
