"""Renamed flags: each old spelling still works, gives what the new one gives, and prints its deprecation
line once; an old and a new spelling with different values is one error line (exit 2)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.camera import save_camera
from robosight.cli import main
from robosight.geometry import Transform
from robosight.synth import Imaging, Placement, Renderer, marker_target
from robosight.synth.scenes import cluttered_background, demo_camera, facing_rotation

MOT15 = Path("/work/shared/data/mot/MOT15-train")


def deprecation(old: str, new: str) -> str:
    return f"robosight: warning: {old} is deprecated, use {new}"


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_same_as_new(capsys, old_argv, new_argv, old_out: Path, new_out: Path, renames) -> None:
    """Both spellings exit 0 and write byte-identical ``*_out``; the old prints each rename's line once
    (and nothing else on stderr), the new prints none."""
    code, _, err = run(new_argv, capsys)
    assert code == 0 and "deprecated" not in err, err
    code, _, err = run(old_argv, capsys)
    assert code == 0, err
    assert err.splitlines() == [deprecation(old, new) for old, new in renames]
    assert old_out.read_bytes() == new_out.read_bytes()


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("names")
    cam = demo_camera()
    save_camera(cam, d / "cam.yaml")
    p = (0.03, 0.01, 0.5)
    res = Renderer(cam).render([Placement(marker_target("6x6_250", 7, 0.04), Transform.from_rt(facing_rotation(np.array(p)), p))],
                               cluttered_background(cam.size), Imaging(blur_sigma_px=0.6, noise_sigma=2.0),
                               np.random.default_rng(0))
    cv2.imwrite(str(d / "view.png"), res.image)
    return d


def test_markers_detect_length_mm_is_marker_mm(scene, tmp_path, capsys):
    base = ["markers", "detect", str(scene / "view.png"), "--camera", str(scene / "cam.yaml"), "--no-progress"]
    assert_same_as_new(capsys, [*base, "--length-mm", "40", "--out", str(tmp_path / "old")],
                       [*base, "--marker-mm", "40", "--out", str(tmp_path / "new")],
                       tmp_path / "old" / "poses.jsonl", tmp_path / "new" / "poses.jsonl",
                       [("--length-mm", "--marker-mm")])


@pytest.mark.parametrize(
    "old,new,renames",
    [
        (["--length-mm", "30"], ["--marker-mm", "30"], [("--length-mm", "--marker-mm")]),
        (["--layout", "grid", "--cols", "3", "--rows", "2", "--separation-mm", "8"],
         ["--layout", "grid", "--markers-x", "3", "--markers-y", "2", "--separation-mm", "8"],
         [("--cols", "--markers-x"), ("--rows", "--markers-y")]),
        (["--ids", "0-16", "--layout", "charuco", "--cols", "5", "--rows", "7", "--square-mm", "30", "--length-mm", "22"],
         ["--ids", "0-16", "--layout", "charuco", "--squares-x", "5", "--squares-y", "7", "--square-mm", "30",
          "--marker-mm", "22"],
         [("--length-mm", "--marker-mm"), ("--cols", "--squares-x"), ("--rows", "--squares-y")]),
    ],
    ids=["sheet", "grid", "charuco"],
)
def test_markers_generate_old_flags(tmp_path, capsys, old, new, renames):
    base = ["markers", "generate", "--ids", "0-5"] if "charuco" not in old else ["markers", "generate"]
    assert_same_as_new(capsys, [*base, *old, "--out", str(tmp_path / "old.svg")],
                       [*base, *new, "--out", str(tmp_path / "new.svg")],
                       tmp_path / "old.svg", tmp_path / "new.svg", renames)


def test_markers_generate_marker_mm_defaults_to_50(tmp_path, capsys):
    assert main(["markers", "generate", "--ids", "1", "--out", str(tmp_path / "a.svg")]) == 0
    assert main(["markers", "generate", "--ids", "1", "--marker-mm", "50", "--out", str(tmp_path / "b.svg")]) == 0
    assert (tmp_path / "a.svg").read_bytes() == (tmp_path / "b.svg").read_bytes()


def test_demo_corners_is_corner_refinement(tmp_path, capsys):
    base = ["demo", "--duration", "0.2", "--fps", "10", "--no-video", "--no-progress"]
    assert_same_as_new(capsys, [*base, "--corners", "subpix", "--out", str(tmp_path / "old")],
                       [*base, "--corner-refinement", "subpix", "--out", str(tmp_path / "new")],
                       tmp_path / "old" / "poses.jsonl", tmp_path / "new" / "poses.jsonl",
                       [("--corners", "--corner-refinement")])


def test_track_eval_min_conf_is_conf(tmp_path, capsys):
    pytest.importorskip("trackeval")
    if not (MOT15 / "TUD-Campus").is_dir():
        pytest.skip("MOT15-train not in ../shared/data/mot")
    base = ["track", "eval", "--data", str(MOT15), "--sequences", "TUD-Campus", "--tracker", "sort"]
    code, new_text, err = run([*base, "--conf", "0.9"], capsys)
    assert code == 0 and "deprecated" not in err
    code, old_text, err = run([*base, "--min-conf", "0.9"], capsys)
    assert code == 0 and err.splitlines() == [deprecation("--min-conf", "--conf")]

    def scores(text: str) -> str:  # the table, less the timing line (fps differ from run to run)
        return text.split("\n\n")[0]

    assert scores(old_text) == scores(new_text) and "TUD-Campus" in scores(new_text)
    code, unfiltered, _ = run(base, capsys)
    assert code == 0 and scores(unfiltered) != scores(new_text)  # the threshold reached the evaluation


def test_calibrate_squares_and_model_are_squares_xy_and_camera_model(tmp_path, capsys, monkeypatch):
    import importlib

    from robosight.errors import InputError

    calls: list[dict] = []

    def fake_run_calibration(inputs, **kwargs):
        calls.append(kwargs)
        raise InputError("stop here")

    # The solve the command calls (robosight.calib.run_calibration, or the app that wraps it).
    for module, name in (("robosight.calib", "run_calibration"), ("robosight.apps.calibrate", "run_calibrate")):
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        if hasattr(mod, name):
            monkeypatch.setattr(mod, name, fake_run_calibration)
    base = ["calibrate", str(tmp_path), "--out", str(tmp_path / "cam.yaml"), "--square-mm", "30", "--pattern",
            "charuco", "--marker-mm", "22"]
    code, _, err = run([*base, "--squares-x", "5", "--squares-y", "7", "--camera-model", "fisheye"], capsys)
    assert code == 2 and err.splitlines() == ["robosight: error: stop here"]
    code, _, err = run([*base, "--squares", "5x7", "--model", "fisheye"], capsys)
    assert code == 2 and err.splitlines() == [deprecation("--model", "--camera-model"),
                                              deprecation("--squares", "--squares-x/--squares-y"),
                                              "robosight: error: stop here"]
    assert calls[0] == calls[1]
    assert (calls[0]["cols"], calls[0]["rows"], calls[0]["model"]) == (5, 7, "fisheye")


def test_bench_markers_force_is_overwrite(tmp_path, capsys, monkeypatch):
    import robosight.bench.markers as bench

    monkeypatch.setattr(bench, "run_marker_bench", lambda **kw: None)
    monkeypatch.setattr(bench, "format_report", lambda r: "table\n")
    out = tmp_path / "bench.md"
    out.write_text("previous\n")
    argv = ["bench", "markers", "--no-tracking", "--no-ambiguity", "--no-crowd", "--no-video-speed",
            "--no-real-photos", "--out", str(out)]
    code, _, err = run(argv, capsys)
    assert code == 2 and "--overwrite" in err  # refused: the file exists
    code, _, err = run([*argv, "--force"], capsys)
    assert code == 0 and err.splitlines() == [deprecation("--force", "--overwrite")]
    assert out.read_text() == "table\n"


@pytest.mark.parametrize(
    "argv,both",
    [
        (["markers", "generate", "--out", "{tmp}/a.svg", "--marker-mm", "40", "--length-mm", "50"],
         "--length-mm is the deprecated spelling of --marker-mm"),
        (["markers", "generate", "--out", "{tmp}/a.svg", "--layout", "grid", "--markers-x", "3", "--cols", "4",
          "--markers-y", "2", "--separation-mm", "5"], "--cols is the deprecated spelling of --markers-x"),
        (["markers", "generate", "--out", "{tmp}/a.svg", "--layout", "charuco", "--squares-x", "5", "--squares-y",
          "7", "--rows", "6", "--square-mm", "30"], "--rows is the deprecated spelling of --squares-y"),
        (["markers", "detect", "{tmp}/x.png", "--marker-mm", "40", "--length-mm", "41"],
         "--length-mm is the deprecated spelling of --marker-mm"),
        (["demo", "--out", "{tmp}/d", "--corner-refinement", "edges", "--corners", "none"],
         "--corners is the deprecated spelling of --corner-refinement"),
        (["track", "eval", "--data", "{tmp}", "--conf", "0.5", "--min-conf", "0.6"],
         "--min-conf is the deprecated spelling of --conf"),
        (["calibrate", "{tmp}", "--out", "{tmp}/c.yaml", "--square-mm", "30", "--camera-model", "pinhole",
          "--model", "fisheye"], "--model is the deprecated spelling of --camera-model"),
        (["calibrate", "{tmp}", "--out", "{tmp}/c.yaml", "--square-mm", "30", "--pattern", "charuco",
          "--squares-x", "5", "--squares-y", "7", "--squares", "5x8", "--marker-mm", "20"],
         "--squares is the deprecated spelling of --squares-x/--squares-y"),
    ],
    ids=["marker-mm", "grid-cols", "charuco-rows", "detect-marker-mm", "corners", "conf", "camera-model",
         "squares"],
)
def test_old_and_new_spelling_with_different_values_is_one_error_line(tmp_path, capsys, argv, both):
    code, _, err = run([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert code == 2
    assert err.splitlines() == [err.strip()] and err.startswith(f"robosight: error: {both}")
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_old_and_new_spelling_with_the_same_value_is_a_warning(tmp_path, capsys):
    argv = ["markers", "generate", "--out", str(tmp_path / "a.svg"), "--marker-mm", "40", "--length-mm", "40"]
    code, _, err = run(argv, capsys)
    assert code == 0 and err.splitlines() == [deprecation("--length-mm", "--marker-mm")]


@pytest.mark.parametrize("command,old", [
    (["markers", "detect"], ["--length-mm"]),
    (["markers", "generate"], ["--length-mm", "--cols", "--rows"]),
    (["calibrate"], ["--squares ", "--model"]),
    (["demo"], ["--corners"]),
    (["track", "eval"], ["--min-conf"]),
    (["bench", "markers"], ["--force"]),
])
def test_old_spellings_are_hidden_from_help(capsys, command, old):
    assert main([*command, "--help"]) == 0
    text = capsys.readouterr().out
    for flag in old:
        assert flag not in text
