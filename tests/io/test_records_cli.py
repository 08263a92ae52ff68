"""`robosight records validate | schema`, through main() (exit codes, one-line errors) and typer's runner."""

from __future__ import annotations

import json
import shutil

import pytest
from typer.testing import CliRunner

from robosight.cli import main
from robosight.cli.app import app
from robosight.cli.records import records_app
from robosight.io import FORMATS
from robosight.io.records import shipped_schema_text


@pytest.fixture(autouse=True)
def _records_registered():
    """The group on the main app, as `robosight records`: registered by robosight.cli; added here for the
    test's duration only while it is not."""
    if any(g.typer_instance is records_app for g in app.registered_groups):
        yield
        return
    app.add_typer(records_app, name="records")
    try:
        yield
    finally:
        app.registered_groups[:] = [g for g in app.registered_groups if g.typer_instance is not records_app]


def _one_line(text: str) -> str:
    lines = [x for x in text.splitlines() if x.strip()]
    assert len(lines) == 1, text
    return lines[0]


@pytest.mark.parametrize("name", list(FORMATS))
def test_validate_prints_one_summary_line_for_a_good_file(real_record_files, capsys, name):
    path = real_record_files[name]
    n = path.read_text().count("\n") - 1
    assert main(["records", "validate", str(path)]) == 0
    out = capsys.readouterr()
    assert _one_line(out.out) == (f"{path}: {name} version {FORMATS[name].version}, {n} records, "
                                  "truncated last line: no")
    assert out.err == ""


def test_validate_reports_a_cut_off_last_line_and_still_succeeds(real_record_files, tmp_path, capsys):
    path = shutil.copy(real_record_files["robosight.arm_track"], tmp_path / "arm.jsonl")
    text = path.read_text()
    n_lines = text.count("\n")
    path.write_text(text[:-30])
    assert main(["records", "validate", str(path)]) == 0
    out = capsys.readouterr()
    assert _one_line(out.out).endswith(f", {n_lines - 2} records, truncated last line: yes (line {n_lines}, dropped)")
    assert out.err == ""


def test_validate_names_a_version_1_file_read_as_version_2(tmp_path, capsys):
    path = tmp_path / "old.jsonl"
    path.write_text(json.dumps({"header": {"format": "robosight.poses", "format_version": 1}}) + "\n"
                    + json.dumps({"t": 0.0, "index": 0, "markers": {}}) + "\n")
    assert main(["records", "validate", str(path)]) == 0
    assert "robosight.poses version 1 (read as version 2), 1 records" in capsys.readouterr().out


def test_validate_stops_at_the_first_invalid_record_with_exit_2_naming_line_and_field(real_record_files, tmp_path,
                                                                                      capsys):
    lines = real_record_files["robosight.detections"].read_text().splitlines()
    bad = json.loads(lines[3])
    bad["objects"][1]["xyxy_px"] = [1, 2, 3]
    lines[3] = json.dumps(bad)
    lines[5] = '{"t": broken'  # a later problem is not reached
    path = tmp_path / "tracks.jsonl"
    path.write_text("\n".join(lines) + "\n")
    assert main(["records", "validate", str(path)]) == 2
    out = capsys.readouterr()
    line = _one_line(out.err)
    assert line.startswith("robosight: error:") and "field 'objects[1].xyxy_px'" in line and "line 4:" in line
    assert out.out == ""


@pytest.mark.parametrize(
    "content,needle",
    [
        ('{"header": {"format": "robosight.poses", "format_version": 9}}\n', "newer"),
        ('{"header": {"format": "robosight.cats", "format_version": 1}}\n', "unknown format"),
        ('{"t": 0}\n', "not a header"),
    ],
)
def test_validate_refuses_unknown_formats_and_versions_with_exit_2(tmp_path, capsys, content, needle):
    path = tmp_path / "x.jsonl"
    path.write_text(content)
    assert main(["records", "validate", str(path)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert needle in line and "line 1" in line and "Traceback" not in line


@pytest.mark.parametrize("record, needle", [
    ('{"t": NaN, "index": 0, "markers": []}', "NaN is not JSON"),
    ('{"t": 0.0, "index": Infinity, "markers": []}', "Infinity is not JSON"),
    ('{"t": 0.0, "index": ' + "9" * 5000 + ', "markers": []}', "5000 digits"),
])
def test_validate_refuses_what_is_not_standard_json_on_one_line(tmp_path, capsys, record, needle):
    path = tmp_path / "x.jsonl"
    path.write_text(json.dumps({"header": {"format": "robosight.poses", "format_version": 2}}) + "\n" + record + "\n")
    assert main(["records", "validate", str(path)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert needle in line and "line 2" in line and len(line) < 300


def test_validate_refuses_a_fifo_instead_of_waiting_on_it(tmp_path, capsys):
    import os

    fifo = tmp_path / "pipe.jsonl"
    os.mkfifo(fifo)
    assert main(["records", "validate", str(fifo)]) == 2  # would block forever on open() if it were read
    assert "FIFO" in _one_line(capsys.readouterr().err)


def test_validate_of_a_missing_file_is_a_one_line_error(tmp_path, capsys):
    assert main(["records", "validate", str(tmp_path / "none.jsonl")]) == 2
    assert "not found" in _one_line(capsys.readouterr().err)


@pytest.mark.parametrize("name", ["robosight.poses", "detections", "arm_track"])
def test_schema_prints_the_shipped_schema(capsys, name):
    assert main(["records", "schema", name]) == 0
    fmt = FORMATS[name if name.startswith("robosight.") else f"robosight.{name}"]
    out = capsys.readouterr().out
    assert out == shipped_schema_text(fmt) and json.loads(out)["x-format"] == fmt.name


def test_schema_of_an_unknown_format_lists_the_known_ones(capsys):
    assert main(["records", "schema", "cats"]) == 2
    assert "robosight.arm_track" in _one_line(capsys.readouterr().err)


def test_the_group_runs_on_its_own_through_typers_runner(real_record_files):
    runner = CliRunner()
    result = runner.invoke(records_app, ["validate", str(real_record_files["robosight.poses"])])
    assert result.exit_code == 0 and "robosight.poses version 2" in result.output
    assert runner.invoke(records_app, []).exit_code in (0, 2)  # no_args_is_help
    assert "validate" in runner.invoke(records_app, ["--help"]).output
