"""README walk (quickstart, demo, markers): regressions for what a newcomer hit, on rendered ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robosight.cli import main


@pytest.fixture()
def cube_scene(printed_cube):
    """The README's cube (40 mm markers) rendered at 0.45 m (conftest's ``printed_cube``): the folder and the
    true marker poses by id."""
    return printed_cube.folder, printed_cube.marker_poses


def _run(capsys, marker_mm, out):
    code = main(["markers", "detect", "img", "--camera", "cam.yaml", "--marker-mm", marker_mm, "--body", "cube.yaml",
                 "--out", out, "--no-progress"])
    return code, capsys.readouterr().err


def test_a_marker_mm_that_disagrees_with_the_body_file_is_warned_about_in_one_line(cube_scene, capsys):
    d, truth = cube_scene
    code, err = _run(capsys, "50", "wrong")  # the README's --marker-mm 50 with its 40 mm cube
    assert code == 0
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("robosight: warning: cube.yaml gives marker(s) 0, 1, 2, 3, 4, 5")
    assert "a 40 mm side but --marker-mm is 50" in lines[0] and "--marker-mm 40" in lines[0]
    # The warning is earned: the single-marker poses at 50 mm are 25 % too far; the body's are right.
    rec = json.loads((d / "wrong" / "poses.jsonl").read_text().splitlines()[1])
    for m in rec["markers"]:
        assert np.linalg.norm(np.array(m["xyz_m"]) - truth[m["id"]].translation) > 0.05


def test_a_matching_marker_mm_gives_no_warning_and_the_rendered_poses(cube_scene, capsys):
    d, truth = cube_scene
    code, err = _run(capsys, "40", "right")
    assert code == 0 and err.strip() == ""
    rec = json.loads((d / "right" / "poses.jsonl").read_text().splitlines()[1])
    assert sorted(m["id"] for m in rec["markers"]) == sorted(truth)
    for m in rec["markers"]:
        assert np.linalg.norm(np.array(m["xyz_m"]) - truth[m["id"]].translation) < 0.003


def test_a_missing_body_file_is_refused_before_anything_is_written(cube_scene, capsys):
    d, _ = cube_scene
    code = main(["markers", "detect", "img", "--camera", "cam.yaml", "--marker-mm", "40", "--body", "nope.yaml",
                 "--out", "out", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("robosight: error:") and "nope.yaml" in err and "Traceback" not in err
    assert not (d / "out").exists()


@pytest.mark.parametrize("marker_mm,needle", [
    ("0.05", "did you mean metres? (0.05 m = 50 mm)"),
    ("5", "did you mean centimetres? (5 cm = 50 mm)"),  # the side in cm, not mm
    ("2.5", "did you mean centimetres? (2.5 cm = 25 mm)"),
    ("40000", "the unit is millimetres"),
])
def test_marker_mm_in_another_unit_gets_one_prefixed_warning(cube_scene, capsys, marker_mm, needle):
    code = main(["markers", "detect", "img", "--camera", "cam.yaml", "--marker-mm", marker_mm, "--out", "o",
                 "--no-progress"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 0 and len(err) == 1
    assert err[0].startswith("robosight: warning: --marker-mm") and needle in err[0]


@pytest.mark.parametrize("marker_mm", ["10", "40", "145", "2000"])
def test_plausible_marker_sides_get_no_unit_warning(cube_scene, capsys, marker_mm):
    assert main(["markers", "detect", "img", "--camera", "cam.yaml", "--marker-mm", marker_mm, "--out", "o",
                 "--no-progress"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_the_wrong_dictionary_hint_has_the_robosight_prefix(cube_scene, capsys):
    assert main(["markers", "detect", "img", "--dict", "5x5_1000", "--out", "o", "--no-progress"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("robosight: warning: no 5x5_1000 marker found")
