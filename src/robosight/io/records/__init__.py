"""JSONL record formats, declared once: name, current version, units and per-record schema (pydantic v2
models); their reader and their JSON Schema files.

A record file is one JSON object per line: first ``{"header": {"format": ..., "format_version": ...,
"units": {...}, ...}}``, then one record per frame. :class:`~robosight.io.sinks.JsonlSink` writes the
header from the declaration here (:data:`FORMATS`); :func:`read_records` reads any declared format back
as typed records, every version as the current one.

=========================  =======  ================================  ======================================
format                     version  record (frame) model              written by
=========================  =======  ================================  ======================================
``robosight.poses``        2        :class:`PosesRecord`              :func:`~robosight.io.sinks.pose_record`
``robosight.detections``   1        :class:`DetectionsRecord`         :func:`~robosight.io.sinks.detection_record`
``robosight.arm_track``    1        :class:`ArmTrackRecord`           :func:`~robosight.apps.arm.arm_record`
=========================  =======  ================================  ======================================

Each format's header model (:class:`PosesHeader`, ...) keeps fields beyond the declared ones; records
are strict (see :mod:`robosight.io.records.base`). The JSON Schema of each format
(``robosight/io/schemas/<format>.schema.json``) is generated from these models
(:mod:`robosight.io.records.schema`).
"""

from robosight.io.records.arm_track import (
    ARM_TRACK,
    ArmEntry,
    ArmTrackHeader,
    ArmTrackRecord,
)
from robosight.io.records.base import (
    CameraEntry,
    HeaderModel,
    RecordFormat,
    RecordModel,
)
from robosight.io.records.detections import (
    DETECTIONS,
    DetectionsHeader,
    DetectionsRecord,
    ObjectEntry,
)
from robosight.io.records.poses import (
    POSE_FIELDS,
    POSES,
    BodyEntry,
    MarkerEntry,
    PosesHeader,
    PosesRecord,
)
from robosight.io.records.reader import (
    FORMATS,
    RecordHeader,
    RecordReader,
    TruncatedRecordWarning,
    read_pose_records,
    read_records,
)
from robosight.io.records.schema import (
    find_format,
    json_schema,
    schema_text,
    shipped_schema_text,
    write_schemas,
)

__all__ = [
    "ARM_TRACK",
    "DETECTIONS",
    "FORMATS",
    "POSES",
    "POSE_FIELDS",
    "ArmEntry",
    "ArmTrackHeader",
    "ArmTrackRecord",
    "BodyEntry",
    "CameraEntry",
    "DetectionsHeader",
    "DetectionsRecord",
    "HeaderModel",
    "MarkerEntry",
    "ObjectEntry",
    "PosesHeader",
    "PosesRecord",
    "RecordFormat",
    "RecordHeader",
    "RecordModel",
    "RecordReader",
    "TruncatedRecordWarning",
    "find_format",
    "json_schema",
    "read_pose_records",
    "read_records",
    "schema_text",
    "shipped_schema_text",
    "write_schemas",
]
