"""`robosight run pipeline.yaml`: every example config runs, configs are validated with the YAML path in
the error, and a command's `--print-config` YAML run through `robosight run` writes byte-identical records."""

from __future__ import annotations

import json
import re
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


def _arm_example_overrides(d: Path, out: Path) -> list[str]:
    from robosight.robot import data_path

    return [f"source.input={d / 'arm.mp4'}", f"source.camera={d / 'cam.yaml'}",
            f"stages[0].arm={data_path('desktop_4dof')}", f"sinks[0].path={out / 'arm.jsonl'}",
            f"sinks[1].path={out / 'arm_arm.mp4'}"]


def test_arm_tracker_example_fits_the_joints_of_a_rendered_arm(arm_video, tmp_path, capsys):
    d, truth = arm_video
    out = tmp_path / "arm"
    code = _run_example("arm_tracker.yaml", _arm_example_overrides(d, out))
    assert code == 0
    recs = _records(out / "arm.jsonl")[1:]
    assert len(recs) == len(truth)
    q = np.array([[np.nan if v is None else v for v in r["arm"]["q_rad"]] for r in recs], float)
    ok = np.isfinite(q).all(axis=1)
    assert ok.sum() >= len(truth) - 1
    assert np.degrees(np.abs(q[ok] - truth[ok])).max() < 3.0
    # The summary is the arm's, as `arm track` prints it: not a tally of the markers the arm stage saw.
    summary = [line for line in capsys.readouterr().out.splitlines() if line.startswith("frames ")]
    assert len(summary) == 1 and "; markers " not in summary[0], summary
    estimated = re.search(r"; arm estimated in (\d+), no arm markers in 0; \d+ frames/s$", summary[0])
    assert estimated is not None and int(estimated.group(1)) >= len(truth) - 1, summary


def test_arm_tracker_example_announces_the_joint_stream_port_a_client_reads(arm_video, tmp_path, capsys,
                                                                             monkeypatch, joint_servers):
    """The example's ``joint_stream`` sink binds a free port: `robosight run` prints it once, before the
    first frame, and a receiver connected to the printed port on 127.0.0.1 gets the joints."""
    import time

    import typer

    from robosight.io.joint_stream import JointStreamReceiver

    servers = joint_servers
    receivers: list = []
    echo = typer.echo

    def echo_and_connect(message=None, *args, **kwargs):
        echo(message, *args, **kwargs)
        text = str(message)
        if text.startswith("joint stream: tcp://127.0.0.1:"):
            port = int(text.split("tcp://127.0.0.1:", 1)[1].split()[0])
            rx = JointStreamReceiver("127.0.0.1", port, reconnect=False, timeout_s=2.0)
            receivers.append(rx)
            assert rx.wait_connected(5.0)
            deadline = time.monotonic() + 5.0  # the server has taken the client in before the first frame
            while servers and servers[0].clients < 1 and time.monotonic() < deadline:
                time.sleep(0.01)

    monkeypatch.setattr(typer, "echo", echo_and_connect)
    d, truth = arm_video
    try:
        assert _run_example("arm_tracker.yaml", _arm_example_overrides(d, tmp_path / "arm")) == 0
        lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("joint stream:")]
        assert len(lines) == 1, lines
        assert len(servers) == 1 and lines[0].startswith(f"joint stream: tcp://127.0.0.1:{servers[0].port} ")
        assert len(receivers) == 1 and receivers[0].wait_for(1, 5.0)
        assert receivers[0].latest is not None and len(receivers[0].latest.q_rad) == truth.shape[1]
    finally:
        for rx in receivers:
            rx.close()


# ----- config defects: duplicate keys, coerced types, dry-run = run's checks, DDS beyond loopback, empty folders


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("robosight: error: "), err
    return err[0]


@pytest.mark.parametrize("text, key, line", [
    ("source: {input: a.mp4}\nsource: {input: b.mp4}\nstages: [{type: markers}]\n", "source", 2),
    ("source: {input: a.mp4}\nstages:\n- type: detect\n  model: hog\n  model: 'color:red'\n", "model", 5),
    ("source: {input: a.mp4, max_frames: 3, max_frames: 4}\nstages: [{type: markers}]\n", "max_frames", 1),
], ids=["top-level", "stage", "flow-mapping"])
def test_a_duplicate_key_is_refused_naming_the_key_and_its_line(tmp_path, capsys, text, key, line):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(text)
    with pytest.raises(FileFormatError, match=rf"line {line}, .*duplicate key '{key}'"):
        load_config(cfg)
    assert main(["run", str(cfg), "--dry-run"]) == 2
    message = _one_error_line(capsys)
    assert f"'{key}'" in message and f"line {line}" in message and "p.yaml" in message


def test_a_key_repeated_in_another_mapping_or_over_a_yaml_merge_is_no_duplicate(tmp_path):
    cfg = tmp_path / "p.yaml"
    cfg.write_text("source: {input: a.mp4}\nstages:\n- &d {type: detect, model: hog, conf: 0.5}\n"
                   "- {<<: *d, conf: 0.25}\nsinks:\n- {type: records, path: a.jsonl}\n- {type: records, path: b.jsonl}\n")
    config = load_config(cfg)
    assert [s.conf for s in config.stages] == [0.5, 0.25]  # type: ignore[union-attr]
    assert [s.path.name for s in config.sinks] == ["a.jsonl", "b.jsonl"]  # type: ignore[union-attr]


_SOURCE = {"input": "x.mp4"}
_DETECT = {"type": "detect", "model": "hog"}


@pytest.mark.parametrize("data, where", [
    ({"source": _SOURCE, "stages": [{**_DETECT, "threads": True}]}, "stages[0].threads"),
    ({"source": _SOURCE, "stages": [{**_DETECT, "threads": 2.5}]}, "stages[0].threads"),
    ({"source": _SOURCE, "stages": [{**_DETECT, "threads": 2.0}]}, "stages[0].threads"),
    ({"source": _SOURCE, "stages": [{**_DETECT, "threads": "2"}]}, "stages[0].threads"),
    ({"source": _SOURCE, "stages": [{**_DETECT, "imgsz": True}]}, "stages[0].imgsz"),
    ({"source": {**_SOURCE, "max_frames": True}, "stages": [_DETECT]}, "source.max_frames"),
    ({"source": {**_SOURCE, "width": 640.5}, "stages": [_DETECT]}, "source.width"),
    ({"source": {**_SOURCE, "height": False}, "stages": [_DETECT]}, "source.height"),
    ({"source": {**_SOURCE, "fps": True}, "stages": [_DETECT]}, "source.fps"),
    ({"source": {**_SOURCE, "duration_s": True}, "stages": [_DETECT]}, "source.duration_s"),
    ({"source": _SOURCE, "stages": [{"type": "markers", "marker_length_m": True}]}, "stages[0].marker_length_m"),
    ({"source": _SOURCE, "stages": [_DETECT, {"type": "track", "trail": True}]}, "stages[1].trail"),
    ({"source": _SOURCE, "stages": [_DETECT, {"type": "track", "max_gap": 1.5}]}, "stages[1].max_gap"),
    ({"source": _SOURCE, "stages": [_DETECT], "sinks": [{"type": "live", "port": True}]}, "sinks[0].port"),
    ({"source": _SOURCE, "stages": [_DETECT], "sinks": [{"type": "live", "quality": 80.0}]}, "sinks[0].quality"),
    ({"source": _SOURCE, "stages": [_DETECT], "sinks": [{"type": "live", "max_width": True}]}, "sinks[0].max_width"),
    ({"source": _SOURCE, "stages": [_DETECT], "sinks": [{"type": "dds", "domain_id": True}]}, "sinks[0].domain_id"),
    ({"source": _SOURCE, "stages": [{"type": "arm", "arm": "a.yaml"}],
      "sinks": [{"type": "viewer", "image_every": True}]}, "sinks[0].image_every"),
    ({"source": _SOURCE, "stages": [{"type": "arm", "arm": "a.yaml"}],
      "sinks": [{"type": "joint_stream", "port": 1.0}]}, "sinks[0].port"),
    ({"source": _SOURCE, "stages": [_DETECT], "sinks": [{"type": "video", "path": "v.mp4", "fps": True}]},
     "sinks[0].fps"),
    # Booleans are true or false, never "yes", 1 or "true".
    ({"source": _SOURCE, "stages": [_DETECT], "overwrite": 1}, "overwrite"),
    ({"source": _SOURCE, "stages": [_DETECT], "overwrite": "yes"}, "overwrite"),
    ({"source": _SOURCE, "stages": [{"type": "markers", "video_mode": "true"}]}, "stages[0].video_mode"),
    ({"source": _SOURCE, "stages": [{"type": "markers", "smooth": 1}]}, "stages[0].smooth"),
    ({"source": _SOURCE, "stages": [_DETECT, {"type": "track", "offline": "yes"}]}, "stages[1].offline"),
    ({"source": _SOURCE, "stages": [_DETECT, {"type": "track", "cmc": 0}]}, "stages[1].cmc"),
    ({"source": _SOURCE, "stages": [_DETECT, {"type": "track", "link": "no"}]}, "stages[1].link"),
    ({"source": _SOURCE, "stages": [_DETECT], "sinks": [{"type": "live", "keep_serving": "yes"}]},
     "sinks[0].keep_serving"),
    ({"source": _SOURCE, "stages": [_DETECT], "sinks": [{"type": "dds", "loopback": 1}]}, "sinks[0].loopback"),
    ({"source": _SOURCE, "stages": [{"type": "arm", "arm": "a.yaml"}], "sinks": [{"type": "viewer", "serve": 1}]},
     "sinks[0].serve"),
])
def test_a_bool_or_a_float_is_not_taken_for_an_int_nor_text_or_a_number_for_a_bool(data, where):
    with pytest.raises(FileFormatError) as info:
        config_from_data(data, "p.yaml")
    assert info.value.field == where


def test_plain_yaml_integers_and_booleans_still_work(tmp_path):
    cfg = tmp_path / "p.yaml"
    cfg.write_text("source: {input: a.mp4, width: 640, height: 480, fps: 30, max_frames: 10, duration_s: 2}\n"
                   "stages:\n- {type: detect, model: hog, threads: 2, imgsz: 320, conf: 1}\n"
                   "- {type: track, trail: 5, max_gap: 3, cmc: false, offline: true, link: no}\n"
                   "sinks:\n- {type: live, port: 8080, quality: 90, max_width: 320, keep_serving: true}\n"
                   "overwrite: true\n")
    config = load_config(cfg, ["stages[0].threads=3", "stages[0].iou=1e-1"])
    detect, track = config.stages
    assert (config.source.width, config.source.fps, config.source.max_frames) == (640, 30.0, 10)
    assert (detect.threads, detect.imgsz, detect.conf, detect.iou) == (3, 320, 1.0, 0.1)  # type: ignore[union-attr]
    assert (track.trail, track.cmc, track.offline, track.link) == (5, False, True, False)  # type: ignore[union-attr]
    assert config.sinks[0].port == 8080 and config.overwrite is True  # type: ignore[union-attr]


@pytest.mark.parametrize("sink, words", [
    ({"type": "live", "host": "0.0.0.0"}, ("sinks[0].token", "0.0.0.0", "token")),
    ({"type": "live", "host": "192.168.1.20", "token": "short"}, ("sinks[0].token", "16 to 256")),
    ({"type": "foxglove", "host": "0.0.0.0"}, ("sinks[0].host", "127.0.0.1")),
    ({"type": "foxglove", "token": "a-token-of-twenty-chars"}, ("sinks[0].token", "takes no token")),
    ({"type": "dds", "loopback": False}, ("sinks[0].allow_remote", "allow_remote: true")),
    ({"type": "dds", "allow_remote": True}, ("sinks[0].allow_remote", "loopback: false")),
], ids=["live-no-token", "live-short-token", "foxglove-host", "foxglove-token", "dds-no-opt-in", "dds-opt-in-alone"])
def test_dry_run_refuses_the_servers_a_run_refuses(inputs, tmp_path, capsys, sink, words):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {"input": str(inputs / "discs.mp4")},
                               "stages": [{"type": "detect", "model": "color:red"}], "sinks": [sink]}))
    assert main(["run", str(cfg), "--dry-run"]) == 2
    message = _one_error_line(capsys)
    for word in words:
        assert word in message, message
    assert main(["run", str(cfg), "--no-progress"]) == 2  # the run refuses it with the same line
    assert _one_error_line(capsys) == message


def test_joint_stream_beyond_loopback_needs_a_token_in_the_config_too():
    data = {"source": _SOURCE, "stages": [{"type": "arm", "arm": "a.yaml"}],
            "sinks": [{"type": "joint_stream", "host": "0.0.0.0"}]}
    with pytest.raises(FileFormatError, match="token") as info:
        config_from_data(data, "p.yaml")
    assert info.value.field == "sinks[0].token"
    data["sinks"][0]["token"] = "a-token-of-twenty-chars"
    assert config_from_data(data, "p.yaml").sinks[0].token == "a-token-of-twenty-chars"  # type: ignore[union-attr]


def test_dds_beyond_loopback_is_an_explicit_opt_in_shown_by_dry_run(inputs, tmp_path, capsys):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(f"source: {{input: {inputs / 'discs.mp4'}}}\nstages: [{{type: detect, model: 'color:red'}}]\n"
                   "sinks: [{type: dds, loopback: false, allow_remote: true}]\n")
    assert main(["run", str(cfg), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "sinks[0] dds" in out and "beyond loopback" in out
    assert "allow_remote: true" in load_config(cfg).to_yaml()


@pytest.mark.parametrize("stages, sinks, source", [
    ([{"type": "undistort"}], [{"type": "records", "path": "r.jsonl"}], {}),
    ([_DETECT, {"type": "track", "offline": True}], [], {"input": "camera:0"}),
    ([_DETECT], [], {"input": "bag:"}),
    ([_DETECT], [], {"input": "dds:/"}),
], ids=["undistort-records", "offline-live", "bag-no-path", "dds-no-topic"])
def test_dry_run_refuses_the_config_only_mistakes_a_run_refuses(tmp_path, capsys, stages, sinks, source):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {**_SOURCE, "camera": "cam.yaml", **source}, "stages": stages,
                               "sinks": sinks}))
    assert main(["run", str(cfg), "--dry-run"]) == 2
    _one_error_line(capsys)


@pytest.fixture
def corrupt_images(tmp_path):
    """A folder holding one image that cannot be decoded: the run opens it and processes nothing."""
    folder = tmp_path / "corrupt"
    folder.mkdir()
    (folder / "a.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(50))
    return folder


def test_a_run_that_wrote_nothing_leaves_no_new_empty_folder(corrupt_images, tmp_path, capsys):
    kept = tmp_path / "kept"
    kept.mkdir()  # existed before: stays, though the run writes nothing in it
    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {"input": str(corrupt_images)},
                               "stages": [{"type": "detect", "model": "color:red"}],
                               "sinks": [{"type": "records", "path": str(tmp_path / "new" / "deep" / "r.jsonl")},
                                         {"type": "images", "folder": str(tmp_path / "new_images")},
                                         {"type": "video", "path": str(kept / "a" / "v.mp4")}]}))
    assert main(["run", str(cfg), "--no-progress"]) == 1
    assert "nothing was written" in capsys.readouterr().err
    assert not (tmp_path / "new").exists() and not (tmp_path / "new_images").exists()
    assert kept.is_dir() and not (kept / "a").exists()


def test_a_run_refused_at_a_later_sink_leaves_no_folder_an_earlier_sink_made(inputs, tmp_path, capsys):
    taken = tmp_path / "taken.mp4"
    taken.write_bytes(b"a previous video")
    full = tmp_path / "full"
    full.mkdir()
    (full / "notes.txt").write_text("not ours")
    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {"input": str(inputs / "discs.mp4")},
                               "stages": [{"type": "detect", "model": "color:red"}],
                               "sinks": [{"type": "records", "path": str(tmp_path / "new" / "r.jsonl")},
                                         {"type": "records", "path": str(full / "r.jsonl")},
                                         {"type": "video", "path": str(taken)}]}))
    assert main(["run", str(cfg), "--no-progress"]) == 2
    assert "exists" in _one_error_line(capsys)
    assert not (tmp_path / "new").exists()
    assert (full / "notes.txt").read_text() == "not ours" and taken.read_bytes() == b"a previous video"


def test_run_names_the_folder_its_images_went_to(inputs, tmp_path, capsys):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {"input": str(inputs / "images")},
                               "stages": [{"type": "detect", "model": "color:red"}],
                               "sinks": [{"type": "records", "path": str(tmp_path / "rec" / "r.jsonl")},
                                         {"type": "images", "folder": str(tmp_path / "img")}]}))
    assert main(["run", str(cfg), "--no-progress"]) == 0
    assert f"3 annotated images in {tmp_path / 'img'}" in capsys.readouterr().out


def test_an_undistort_run_says_its_images_are_undistorted_and_they_are(inputs, tmp_path, capsys):
    from robosight.camera import load_camera

    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {"input": str(inputs / "images"), "camera": str(inputs / "cam640.yaml")},
                               "stages": [{"type": "undistort"}],
                               "sinks": [{"type": "images", "folder": str(tmp_path / "img")}]}))
    assert main(["run", str(cfg), "--no-progress"]) == 0
    assert f"3 undistorted images in {tmp_path / 'img'}" in capsys.readouterr().out
    camera = load_camera(inputs / "cam640.yaml")
    expected = camera.undistort_image(cv2.imread(str(inputs / "images" / "disc_0.png")))
    assert np.array_equal(cv2.imread(str(tmp_path / "img" / "disc_0.png")), expected)


def test_a_rule_of_the_whole_config_built_from_flags_is_its_problem_alone(capsys):
    assert main(["track", "run", "camera:0", "--model", "color:red", "--offline", "--no-progress"]) == 2
    assert _one_error_line(capsys).startswith("robosight: error: offline tracking needs recorded data")


# ----- --dry-run checks, without opening or writing anything, what the run would refuse


def _dry_and_real(cfg: Path, capsys, *extra: str) -> tuple[str, str]:
    """The one error line of ``run --dry-run`` and that of the real run of ``cfg`` (both exit 2)."""
    assert main(["run", str(cfg), "--dry-run", *extra]) == 2
    dry = _one_error_line(capsys)
    assert main(["run", str(cfg), "--no-progress", *extra]) == 2
    return dry, _one_error_line(capsys)


def test_dry_run_from_another_folder_refuses_the_relative_input_the_run_cannot_find(inputs, tmp_path, capsys,
                                                                                  monkeypatch):
    """A config's relative paths are relative to the current folder (not the YAML file's): from elsewhere
    the run finds no ``run.mp4``, and --dry-run says so with the run's line instead of OK."""
    pipe = tmp_path / "pipe"
    pipe.mkdir()
    (pipe / "run.mp4").write_bytes((inputs / "markers.mp4").read_bytes())
    cfg = pipe / "markers.yaml"
    cfg.write_text("source: {input: run.mp4}\nstages: [{type: markers}]\nsinks: [{type: records, path: out/p.jsonl}]\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    dry, real = _dry_and_real(cfg, capsys)
    assert dry == real == "robosight: error: input not found: run.mp4"
    assert list(elsewhere.iterdir()) == []
    monkeypatch.chdir(pipe)
    assert main(["run", str(cfg), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "source  run.mp4" and lines[-1] == "existing outputs: none"
    assert not (pipe / "out").exists()  # nothing made: the run makes the folder


def _existing_output(kind: str, tmp_path: Path) -> tuple[dict, Path]:
    """A sink of ``kind`` whose output (for the 3 images of ``inputs``) already exists, and that output."""
    out = tmp_path / "out"
    out.mkdir()
    if kind == "images":
        (out / "disc_1.png").write_bytes(b"an old image")
        return {"type": "images", "folder": str(out)}, out / "disc_1.png"
    if kind == "bag":
        (out / "run.bag").mkdir()
        (out / "run.bag" / "metadata.yaml").write_text("old bag\n")
        return {"type": "bag", "path": str(out / "run.bag")}, out / "run.bag"
    target = out / {"records": "d.jsonl", "video": "v.mp4", "mcap": "d.mcap"}[kind]
    target.write_bytes(b"an old output")
    return {"type": kind, "path": str(target)}, target


@pytest.mark.parametrize("kind", ["records", "video", "images", "bag", "mcap"])
def test_dry_run_refuses_an_existing_output_as_the_run_does_and_names_what_overwrite_replaces(inputs, tmp_path,
                                                                                             capsys, kind):
    sink, old = _existing_output(kind, tmp_path)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {"input": str(inputs / "images")},
                               "stages": [{"type": "detect", "model": "color:red"}],
                               "sinks": [{"type": "records", "path": str(tmp_path / "new" / "deep" / "r.jsonl")},
                                         sink]}))
    dry, real = _dry_and_real(cfg, capsys)
    assert dry == real and str(old) in dry and "exists" in dry and "--overwrite" in dry
    assert main(["run", str(cfg), "--dry-run", "--overwrite"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"existing outputs: replaced (overwrite): {old}"
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before + [Path("p.yaml")]


@pytest.mark.parametrize("stages, source, message", [
    ([{"type": "detect", "model": "nope.onnx"}], {},
     "model file not found: nope.onnx (pass the path of an existing .onnx file)"),
    ([{"type": "detect", "model": "nope.pt"}], {},
     "model file not found: nope.pt (pass the path of an existing .pt or .onnx file; robosight never downloads weights)"),
    ([{"type": "markers"}], {"camera": "nope_cam.yaml"}, "camera file not found: nope_cam.yaml"),
    ([{"type": "markers", "marker_length_m": 0.05, "bodies": ["nope_body.yaml"]}], {},
     "body file not found: nope_body.yaml"),
    ([{"type": "arm", "arm": "nope_arm.yaml"}], {}, "arm file not found: nope_arm.yaml"),
    ([{"type": "detect", "model": "color:red"}, {"type": "locate", "object_width_m": 0.06, "handeye": "nope_he.yaml"}],
     {}, "hand-eye file not found: nope_he.yaml"),
    ([{"type": "detect", "model": "color:red"}, {"type": "locate", "depth": "nope_depth"}], {}, "nope_depth"),
], ids=["onnx", "pt", "camera", "body", "arm", "handeye", "depth"])
def test_dry_run_refuses_a_missing_file_the_config_names_with_the_runs_line(inputs, tmp_path, capsys, monkeypatch,
                                                                           stages, source, message):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {"input": str(inputs / "markers.mp4"), "camera": str(inputs / "cam.yaml"),
                                          **source}, "stages": stages,
                               "sinks": [{"type": "records", "path": str(tmp_path / "o" / "r.jsonl")}]}))
    dry, real = _dry_and_real(cfg, capsys)
    assert dry == real and message in dry
    assert sorted(tmp_path.iterdir()) == [cfg]


def test_dry_run_refuses_an_input_folder_without_images_as_the_run_does(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {"input": str(tmp_path / "empty")}, "stages": [{"type": "markers"}]}))
    dry, real = _dry_and_real(cfg, capsys)
    assert dry == real and "no images" in dry


@pytest.mark.parametrize("stages, camera, words", [
    ([{"type": "markers", "marker_length_m": 0.05}], False, "stages[0].marker_length_m needs source.camera"),
    ([{"type": "markers", "bodies": ["b.yaml"]}], True, "stages[0].bodies needs source.camera and marker_length_m"),
    ([{"type": "arm", "arm": "a.yaml"}], False, "stages[0] (arm) needs source.camera"),
    ([{"type": "detect", "model": "color:red"}, {"type": "locate", "object_width_m": 0.06}], False,
     "stages[1] (locate) needs source.camera"),
    ([{"type": "detect", "model": "color:red"}, {"type": "locate", "depth": "source"}], True,
     "stages[1].depth: source needs a bag input"),
    ([{"type": "undistort"}], False, "stages[0] (undistort) needs source.camera"),
], ids=["poses", "bodies", "arm", "locate", "depth-source", "undistort"])
def test_dry_run_refuses_a_stage_the_build_refuses_with_the_runs_line(inputs, tmp_path, capsys, stages, camera, words):
    cfg = tmp_path / "p.yaml"
    source = {"input": str(inputs / "markers.mp4"), **({"camera": str(inputs / "cam.yaml")} if camera else {})}
    cfg.write_text(json.dumps({"source": source, "stages": stages}))
    dry, real = _dry_and_real(cfg, capsys)
    assert dry == real and words in dry


@pytest.mark.parametrize("source", ["camera:0", "ws://127.0.0.1:9/cam", "bag:nope_bag", "dds:/camera/image_raw"])
def test_dry_run_says_it_did_not_check_a_live_or_network_input(tmp_path, capsys, source):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(json.dumps({"source": {"input": source}, "stages": [{"type": "detect", "model": "color:red"}]}))
    assert main(["run", str(cfg), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"source  {source}") and "not checked" in lines[0], lines
    assert lines[-1] == "existing outputs: none"
