"""Each record format is declared once (name, version, units, models); the JSON Schema files shipped with
the package are generated from the models and cannot drift from them."""

from __future__ import annotations

import json

import pytest

from robosight.frames import Frame, Result
from robosight.io import FORMATS, JsonlSink
from robosight.io.records import (
    json_schema,
    schema_text,
    shipped_schema_text,
    write_schemas,
)
from robosight.io.records.schema import SCHEMA_DIR, find_format, schema_file_name

REGENERATE = "regenerate them with: python -m robosight.io.records"


@pytest.mark.parametrize("name", list(FORMATS))
def test_the_shipped_schema_file_is_the_one_the_models_generate(name):
    fmt = FORMATS[name]
    assert (SCHEMA_DIR / schema_file_name(fmt)).is_file(), REGENERATE
    assert shipped_schema_text(fmt) == schema_text(fmt), f"{fmt.name}: the file differs from the models; {REGENERATE}"


def test_no_schema_file_is_shipped_for_a_format_that_is_not_declared():
    assert sorted(p.name for p in SCHEMA_DIR.glob("*.json")) == sorted(schema_file_name(f) for f in FORMATS.values())


def test_write_schemas_writes_every_format_and_leaves_files_that_are_up_to_date(tmp_path):
    written = write_schemas(tmp_path)
    assert sorted(p.name for p in written) == sorted(schema_file_name(f) for f in FORMATS.values())
    assert write_schemas(tmp_path) == []
    for fmt in FORMATS.values():
        assert (tmp_path / schema_file_name(fmt)).read_text() == shipped_schema_text(fmt)


@pytest.mark.parametrize("name", list(FORMATS))
def test_a_schema_describes_a_header_line_or_a_record_of_the_current_version(name):
    fmt = FORMATS[name]
    schema = json_schema(fmt)
    assert schema["$schema"].endswith("2020-12/schema") and schema["x-format"] == name
    assert schema["x-format-version"] == fmt.version and schema["x-units"] == dict(fmt.units)
    defs = schema["$defs"]
    header = defs[fmt.header.__name__]["properties"]
    assert header["format"]["const"] == name and header["format_version"]["maximum"] == fmt.version
    record = defs[fmt.record.__name__]
    assert list(record["properties"]) == list(fmt.fields["frame"]) and record["additionalProperties"] is False
    assert sorted(record["required"]) == sorted(fmt.required["frame"])
    assert {r["$ref"].rsplit("/", 1)[1] for r in schema["anyOf"]} == {f"{fmt.header.__name__}Line", fmt.record.__name__}


@pytest.mark.parametrize("name", list(FORMATS))
def test_every_declared_unit_names_a_field_and_is_in_the_schema(name):
    fmt = FORMATS[name]
    names = {f for fields in fmt.fields.values() for f in fields}
    assert set(fmt.units) <= names
    text = schema_text(fmt)
    for unit in set(fmt.units.values()):
        assert f'"x-unit": "{unit}"' in text


@pytest.mark.parametrize("name", list(FORMATS))
def test_the_sink_writes_the_declared_version_and_units_into_the_header(tmp_path, name):
    path = tmp_path / "r.jsonl"
    sink = JsonlSink(path, record=lambda f, r: {}, header={"format": name})
    sink.write(Frame(None, 0.0, 0), Result())
    sink.close()
    meta = json.loads(path.read_text().splitlines()[0])["header"]
    assert meta == {"format": name, "format_version": FORMATS[name].version, "units": dict(FORMATS[name].units)}


def test_formats_are_found_by_name_with_or_without_the_prefix():
    assert find_format("poses") is find_format("robosight.poses") is FORMATS["robosight.poses"]
    assert FORMATS["robosight.arm_track"].short_name == "arm_track"
    with pytest.raises(Exception, match="known: robosight.poses, robosight.detections, robosight.arm_track"):
        find_format("cats")
