"""`robosight track eval` on a MOTChallenge folder that has its images: camera-motion compensation is on by
default and measurably right (a rendered panning camera, exact ground truth), off with --no-cmc or without
images, and --cmc without images is one clear error."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.bench.track import panning_box_scene
from robosight.cli import main
from robosight.errors import FileFormatError
from robosight.track.mot import read_sequence

pytest.importorskip("trackeval")

SEQINFO = "[Sequence]\nname={name}\nimDir=img1\nframeRate=30\nseqLength={n}\nimWidth=640\nimHeight=480\nimExt=.jpg\n"


def write_panning_sequence(root: Path, n_frames: int = 80, seed: int = 0, images: bool = True,
                           camera: str = "pan") -> Path:
    """A MOTChallenge sequence from the rendered panning scene (``camera``: pan, still or shake, see
    ``robosight.bench.track.CAMERA_MOTIONS``): img1/*.jpg, det.txt (10 % misses, box noise, a few false
    positives) and the exact MOT15-layout gt.txt."""
    scene = panning_box_scene(n_frames, seed, camera)
    seq = root / "PAN-01"
    (seq / "det").mkdir(parents=True)
    (seq / "gt").mkdir()
    rng = np.random.default_rng(seed)
    det_lines, gt_lines = [], []
    for i in range(n_frames):
        truth = scene.truth(i)
        for tid, (x1, y1, x2, y2) in zip(truth.ids.tolist(), truth.xyxy.tolist()):
            gt_lines.append(f"{i + 1},{tid},{x1:.2f},{y1:.2f},{x2 - x1:.2f},{y2 - y1:.2f},1,-1,-1,-1")
        det = scene.detections(i, rng, miss_rate=0.1, fp_rate=0.1, box_noise_px=1.0)
        for (x1, y1, x2, y2), c in zip(det.xyxy.tolist(), det.confidence.tolist()):
            det_lines.append(f"{i + 1},-1,{x1:.2f},{y1:.2f},{x2 - x1:.2f},{y2 - y1:.2f},{c:.3f},-1,-1,-1")
        if images:
            (seq / "img1").mkdir(exist_ok=True)
            assert cv2.imwrite(str(seq / "img1" / f"{i + 1:06d}.jpg"), scene.render_frame(i).image)
    (seq / "det" / "det.txt").write_text("\n".join(det_lines) + "\n")
    (seq / "gt" / "gt.txt").write_text("\n".join(gt_lines) + "\n")
    (seq / "seqinfo.ini").write_text(SEQINFO.format(name="PAN-01", n=n_frames))
    return root


def _eval(capsys, args: list[str]) -> tuple[int, str]:
    code = main(["track", "eval", *args])
    out = capsys.readouterr()
    return code, out.out + out.err


def _combined(text: str) -> dict[str, float]:
    row = next(line for line in text.splitlines() if line.startswith("COMBINED"))
    vals = [float(v) for v in row.split()[1:]]
    return dict(zip(("HOTA", "MOTA", "IDF1", "IDSW", "DetA", "AssA"), vals))


@pytest.fixture(scope="module")
def panning_folder(tmp_path_factory) -> Path:
    return write_panning_sequence(tmp_path_factory.mktemp("mot_pan"))


def test_images_turn_cmc_on_by_default_and_it_cuts_id_switches(panning_folder, capsys):
    code, on = _eval(capsys, ["--data", str(panning_folder)])
    assert code == 0, on
    assert "camera-motion compensation: on" in on
    share = re.search(r"tracker-only ([\d,]+) fps of CPU time \(camera-motion compensation included: "
                      r"([\d.]+) ms/frame of it; the rest ([\d,]+) fps; image reading not counted\)", on)
    assert share, on
    total_ms = 1e3 / float(share[1].replace(",", ""))
    cmc_ms, rest_ms = float(share[2]), 1e3 / float(share[3].replace(",", ""))
    assert 0 < cmc_ms < total_ms and abs(cmc_ms + rest_ms - total_ms) <= 0.02 * total_ms + 0.01
    code, off = _eval(capsys, ["--data", str(panning_folder), "--no-cmc"])
    assert code == 0, off
    assert "camera-motion compensation: off (--no-cmc)" in off
    with_cmc, without = _combined(on), _combined(off)
    # The camera pans 20 px a frame past 12-36 px objects: without CMC the IoU of prediction and detection
    # collapses and tracks break; with it they hold (bench track: 87 -> 0 ID switches on 150 frames).
    assert without["IDSW"] >= 20
    assert with_cmc["IDSW"] <= without["IDSW"] / 4
    assert with_cmc["HOTA"] >= without["HOTA"] + 10.0
    assert with_cmc["IDF1"] >= without["IDF1"] + 10.0


def test_a_tracker_without_cmc_tracks_without_images(panning_folder, capsys):
    code, text = _eval(capsys, ["--data", str(panning_folder), "--tracker", "ocsort"])
    assert code == 0, text
    assert "camera-motion compensation: off (ocsort has none)" in text


def test_without_images_cmc_is_off_and_cmc_insisted_on_is_one_clear_error(tmp_path, capsys):
    root = write_panning_sequence(tmp_path, n_frames=20, images=False)
    code, text = _eval(capsys, ["--data", str(root)])
    assert code == 0, text
    assert re.search(r"camera-motion compensation: off \(no images: sequence PAN-01 has no image .*000001\.jpg", text)
    code, text = _eval(capsys, ["--data", str(root), "--cmc"])
    assert code == 2
    assert "--cmc needs every frame's image" in text
    assert "Traceback" not in text and len(text.strip().splitlines()) == 1


def test_a_missing_middle_image_or_a_wrong_size_one_is_named(tmp_path, capsys):
    root = write_panning_sequence(tmp_path, n_frames=12)
    img = root / "PAN-01" / "img1" / "000007.jpg"
    img.unlink()
    code, text = _eval(capsys, ["--data", str(root), "--cmc"])
    assert code == 2 and "000007.jpg" in text and len(text.strip().splitlines()) == 1
    cv2.imwrite(str(img), np.zeros((240, 320, 3), np.uint8))
    code, text = _eval(capsys, ["--data", str(root)])
    assert code == 2 and "000007.jpg" in text and "320x240" in text and "640x480" in text
    assert len(text.strip().splitlines()) == 1


@pytest.mark.parametrize("line, problem", [("imDir=../escape", "imDir"), ("imDir=a/b", "imDir"),
                                            ("imExt=jpg", "imExt"), ("imExt=.j/pg", "imExt")])
def test_seqinfo_image_fields_cannot_point_out_of_the_sequence(tmp_path, capsys, line, problem):
    """A bad imDir/imExt does not stop scoring without images (MOT15-style data never needs them), turns
    CMC off by default with the reason, and --cmc refuses it in one line."""
    root = write_panning_sequence(tmp_path, n_frames=10)
    ini = root / "PAN-01" / "seqinfo.ini"
    key = line.split("=")[0]
    ini.write_text(re.sub(rf"^{key}=.*$", line, ini.read_text(), flags=re.M))
    seq = read_sequence(root / "PAN-01")
    with pytest.raises(FileFormatError, match=problem):
        seq.image_paths()
    code, text = _eval(capsys, ["--data", str(root)])
    assert code == 0, text
    assert f"camera-motion compensation: off (no images: sequence PAN-01's seqinfo.ini: {problem} must" in text
    code, text = _eval(capsys, ["--data", str(root), "--cmc"])
    assert code == 2 and problem in text and len(text.strip().splitlines()) == 1


def test_image_path_follows_seqinfo(tmp_path):
    seq = tmp_path / "S"
    seq.mkdir()
    (seq / "seqinfo.ini").write_text(SEQINFO.format(name="S", n=3).replace("imDir=img1", "imDir=frames")
                                     .replace("imExt=.jpg", "imExt=.png"))
    s = read_sequence(seq)
    assert s.image_paths() == [seq / "frames" / f"00000{f}.png" for f in (1, 2, 3)]
    assert s.missing_image() == seq / "frames" / "000001.png"
