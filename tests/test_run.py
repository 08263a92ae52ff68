"""`robosight run pipeline.yaml`: every example config runs, configs are validated with the YAML path in
the error, and a command's `--print-config` YAML run through `robosight run` writes byte-identical records."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from robosight.apps.compose import PipelineConfig, config_from_data, load_config
from robosight.camera import save_camera
from robosight.cli import main
from robosight.errors import FileFormatError
from robosight.io import SyntheticSource
from robosight.synth import demo_scene

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A short marker video (raw demo frames), a video of three moving coloured discs, a folder of
    images of them, and the camera file of both."""
    d = tmp_path_factory.mktemp("run_inputs")
    scene = demo_scene(duration_s=0.6, fps=10.0, seed=3)
    save_camera(scene.camera, d / "cam.yaml")
    writer = cv2.VideoWriter(str(d / "markers.mp4"), cv2.VideoWriter.fourcc(*"mp4v"), 10.0, scene.camera.size)
    for frame in SyntheticSource(scene):
        writer.write(frame.image)
    writer.release()
    (d / "images").mkdir()
    writer = cv2.VideoWriter(str(d / "discs.mp4"), cv2.VideoWriter.fourcc(*"mp4v"), 10.0, (640, 480))
    for i in range(8):
        img = np.full((480, 640, 3), 200, np.uint8)
        for k, colour in enumerate([(0, 0, 230), (0, 200, 0), (230, 0, 0)]):
            cv2.circle(img, (120 + 180 * k + 6 * i, 240 + 3 * i), 30, colour, -1)
        writer.write(img)
        if i < 3:
            cv2.imwrite(str(d / "images" / f"disc_{i}.png"), img)
    writer.release()
    save_camera(scene.camera, d / "cam640.yaml")
    return d


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _run_example(name: str, overrides: list[str]) -> int:
    args = ["run", str(EXAMPLES / name), "--no-progress"]
    for o in overrides:
        args += ["--set", o]
    return main(args)


def test_every_example_config_is_valid():
    names = sorted(p.name for p in EXAMPLES.glob("*.yaml"))
    assert names == ["arm_tracker.yaml", "detect_track_3d.yaml", "hsv_blobs.yaml", "markers_webcam.yaml"]
    for name in names:
        assert isinstance(load_config(EXAMPLES / name), PipelineConfig)


def test_markers_webcam_example_runs_with_a_video_standing_in_for_the_camera(inputs, tmp_path):
    out = tmp_path / "webcam"
    code = _run_example("markers_webcam.yaml", [f"source.input={inputs / 'markers.mp4'}",
                                                f"source.camera={inputs / 'cam.yaml'}",
                                                f"sinks[0].path={out / 'poses.jsonl'}",
                                                f"sinks[1].path={out / 'webcam_markers.mp4'}"])
    assert code == 0
    recs = _records(out / "poses.jsonl")
    assert recs[0]["header"]["marker_length_m"] == 0.05 and len(recs) == 7
    assert sum("xyz_m" in m for r in recs[1:] for m in r["markers"]) > 10  # poses solved
    assert (out / "webcam_markers.mp4").stat().st_size > 0


def test_detect_track_3d_example_gives_three_tracks_with_positions(inputs, tmp_path):
    out = tmp_path / "t3d"
    code = _run_example("detect_track_3d.yaml", [f"source.input={inputs / 'discs.mp4'}",
                                                 f"source.camera={inputs / 'cam640.yaml'}",
                                                 f"sinks[0].path={out / 'tracks.jsonl'}",
                                                 f"sinks[1].path={out / 'discs_tracks.mp4'}"])
    assert code == 0
    recs = _records(out / "tracks.jsonl")[1:]
    ids = {o["tracker_id"] for r in recs for o in r["objects"]}
    assert len(ids) == 3
    z = [o["position_cam_m"][2] for r in recs for o in r["objects"] if o.get("position_cam_m")]
    # A 60 px disc of 6 cm at f = 600 px is 0.6 m away.
    assert z and abs(float(np.median(z)) - 0.6) < 0.1


def test_hsv_example_finds_its_tuned_colours(inputs, tmp_path):
    out = tmp_path / "hsv"
    code = _run_example("hsv_blobs.yaml", [f"source.input={inputs / 'images'}", f"sinks[0].path={out / 'd.jsonl'}",
                                           f"sinks[1].folder={out}"])
    assert code == 0
    names = {o["class_name"] for r in _records(out / "d.jsonl")[1:] for o in r["objects"]}
    assert names == {"ball", "cube"}  # the red and the green disc; blue matches neither range


@pytest.mark.parametrize("command", [
    ["markers", "detect", "{inputs}/markers.mp4", "--camera", "{inputs}/cam.yaml", "--marker-mm", "50"],
    ["track", "run", "{inputs}/discs.mp4", "--model", "color:red,green,blue"],
    ["detect", "{inputs}/images", "--model", "color:red,green", "--camera", "{inputs}/cam640.yaml",
     "--object-width-m", "0.06"],
], ids=["markers", "track", "detect-3d"])
def test_a_command_and_run_of_its_printed_config_write_identical_records(inputs, tmp_path, capsys, command):
    argv = [a.replace("{inputs}", str(inputs)) for a in command]
    assert main([*argv, "--out", str(tmp_path / "direct"), "--no-progress"]) == 0
    capsys.readouterr()
    assert main([*argv, "--out", str(tmp_path / "via_run"), "--print-config"]) == 0
    (tmp_path / "p.yaml").write_text(capsys.readouterr().out)
    assert main(["run", str(tmp_path / "p.yaml"), "--no-progress"]) == 0
    (direct,) = (tmp_path / "direct").glob("*.jsonl")
    via = tmp_path / "via_run" / direct.name
    assert via.read_bytes() == direct.read_bytes()


@pytest.mark.parametrize("data,where", [
    ({"source": {"input": "x.mp4"}, "stages": [{"type": "detect", "model": "hog", "conf": 2}]}, "stages[0].conf"),
    ({"source": {"input": "x.mp4"}, "stages": [{"type": "track"}]}, None),
    ({"source": {"input": "x.mp4", "fps": "fast"}, "stages": [{"type": "markers"}]}, "source.fps"),
    ({"source": {"input": "x.mp4"}, "stages": [{"type": "markers", "size": 5}]}, "stages[0].size"),
    ({"stages": [{"type": "markers"}]}, "source"),
    ({"source": {"input": "x.mp4"}, "stages": []}, None),
    ({"source": {"input": "x.mp4"}, "stages": [{"type": "markers"}], "sinks": [{"type": "video"}]}, "sinks[0].path"),
    # Found by a fuzz: a suffix that leaves its folder, an empty folder or input (the current folder), and
    # lists long enough to exhaust open files.
    ({"source": {"input": "x.mp4"}, "stages": [{"type": "markers"}],
      "sinks": [{"type": "images", "folder": "o", "suffix": "../../evil.png"}]}, "sinks[0].suffix"),
    ({"source": {"input": "x.mp4"}, "stages": [{"type": "markers"}], "sinks": [{"type": "images", "folder": ""}]},
     "sinks[0].folder"),
    ({"source": {"input": " "}, "stages": [{"type": "markers"}]}, "source"),
    ({"source": {"input": "x.mp4"}, "stages": [{"type": "markers"}],
      "sinks": [{"type": "records", "path": f"o/{i}.jsonl"} for i in range(33)]}, "sinks"),
    ({"source": {"input": "x.mp4"}, "stages": [{"type": "detect", "model": "hog"}] * 33}, "stages"),
    ({"source": {"input": "x.mp4"}, "stages": [{"type": "markers"}],
      "sinks": [{"type": "records", "path": "o/p.jsonl"}, {"type": "video", "path": "o/../o/p.jsonl"}]}, None),
    ({"source": {"input": "in.jpg"}, "stages": [{"type": "markers"}], "sinks": [{"type": "records", "path": "in.jpg"}],
      "overwrite": True}, None),
])
def test_a_bad_config_names_the_yaml_path(data, where):
    with pytest.raises(FileFormatError) as info:
        config_from_data(data, "p.yaml")
    assert info.value.field == where


def test_dry_run_prints_the_graph_and_writes_nothing(inputs, tmp_path, capsys):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(f"source: {{input: {inputs / 'discs.mp4'}}}\nstages:\n- {{type: detect, model: 'color:red'}}\n"
                   f"- {{type: track}}\nsinks:\n- {{type: records, path: {tmp_path / 'o' / 't.jsonl'}}}\n")
    assert main(["run", str(cfg), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "stages[0] detect" in out and "stages[1] track" in out and "sinks[0] records" in out
    assert not (tmp_path / "o").exists()
    assert main(["run", str(cfg), "--set", "stages[5].model=x"]) == 2
    assert "stages" in capsys.readouterr().err


def test_arm_tracker_example_fits_the_joints_of_a_rendered_arm(tmp_path):
    from robosight.robot import data_path, desktop_4dof
    from robosight.synth.arm import ArmScene

    scene = ArmScene(desktop_4dof(), duration_s=0.6, fps=10.0, seed=2)
    save_camera(scene.camera, tmp_path / "cam.yaml")
    writer = cv2.VideoWriter(str(tmp_path / "arm.mp4"), cv2.VideoWriter.fourcc(*"mp4v"), 10.0, scene.camera.size)
    truth = []
    for i in range(scene.n_frames):
        image, t = scene.render(i)
        writer.write(image)
        truth.append(t.q_true)
    writer.release()
    out = tmp_path / "arm"
    code = _run_example("arm_tracker.yaml", [f"source.input={tmp_path / 'arm.mp4'}", f"source.camera={tmp_path / 'cam.yaml'}",
                                             f"stages[0].arm={data_path('desktop_4dof')}",
                                             f"sinks[0].path={out / 'arm.jsonl'}", f"sinks[1].path={out / 'arm_arm.mp4'}"])
    assert code == 0
    recs = _records(out / "arm.jsonl")[1:]
    assert len(recs) == scene.n_frames
    q = np.array([[np.nan if v is None else v for v in r["arm"]["q_rad"]] for r in recs], float)
    ok = np.isfinite(q).all(axis=1)
    assert ok.sum() >= scene.n_frames - 1
    assert np.degrees(np.abs(q[ok] - np.array(truth)[ok])).max() < 3.0
