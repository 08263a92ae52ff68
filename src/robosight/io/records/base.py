"""What every record format is made of: :class:`RecordFormat` (the declaration), the two model bases
(:class:`HeaderModel`, :class:`RecordModel`) and the fixed-size array types the records use.

Records are validated strictly: ``"7"`` is not an id and ``1`` is not ``true`` (JSON integers are
accepted for numbers); a field a record of this version does not have is an error (a header may carry
fields of its own: a writer's settings). Fixed-size arrays are lists of the stated length, as written.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, StrictInt

#: One record upgrade: ``(path, line, record as written in version v) -> record in version v + 1``; raises
#: :class:`~robosight.errors.FileFormatError` naming ``path``, the field and ``line`` when it cannot.
Upgrade = Callable[[Path, int, dict[str, Any]], dict[str, Any]]

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Vec4 = Annotated[list[float], Field(min_length=4, max_length=4)]
#: A 4x4 homogeneous transform, row-major (``T[r][c]``).
Matrix4 = Annotated[list[Vec4], Field(min_length=4, max_length=4)]
Matrix3 = Annotated[list[Vec3], Field(min_length=3, max_length=3)]
#: The four corners of a marker as (u, v) pixels, TL, TR, BR, BL.
Corners = Annotated[list[Annotated[list[float], Field(min_length=2, max_length=2)]], Field(min_length=4, max_length=4)]
#: A format version: an integer from 1.
Version = Annotated[StrictInt, Field(ge=1)]


class RecordModel(BaseModel):
    """A frame record or an entry in one: strict, no fields beyond the declared ones, immutable."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


class HeaderModel(BaseModel):
    """The base of every header (``{"header": {...}}``, the first line of a file): ``format``,
    ``format_version`` (the version the file was written with), ``units`` (field name -> unit). Fields
    beyond the declared ones are kept (``model_extra``)."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)

    format: str
    format_version: Version
    units: dict[str, str] = Field(default_factory=dict)


class CameraEntry(BaseModel):
    """A camera model as some headers carry it: ``K`` (3x3, pixels), ``dist`` (OpenCV's distortion
    coefficients), ``size`` (width, height in pixels)."""

    model_config = ConfigDict(strict=True, extra="allow", frozen=True)

    K: Matrix3
    dist: list[float]
    size: Annotated[list[StrictInt], Field(min_length=2, max_length=2)]


def model_fields_of(model: type[BaseModel]) -> tuple[str, ...]:
    return tuple(model.model_fields)


def required_fields_of(model: type[BaseModel]) -> tuple[str, ...]:
    return tuple(name for name, info in model.model_fields.items() if info.is_required())


@dataclass(frozen=True)
class RecordFormat:
    """A JSONL record format, declared once.

    ``name`` (the header's ``format``), ``version`` (the version this code writes and reads records as),
    ``units`` (field name -> unit, written into the header), ``header`` and ``record`` (the pydantic
    models of the header and of one frame record, current version), ``entries`` (entry kind -> model:
    ``"frame"`` is ``record``, the others are nested entries such as ``"marker"``), ``upgrades`` (version
    v -> the upgrade of one record from v to v + 1; every version before ``version`` has one) and
    ``description`` (one paragraph, for the JSON Schema)."""

    name: str
    version: int
    units: Mapping[str, str]
    header: type[HeaderModel]
    record: type[RecordModel]
    entries: Mapping[str, type[BaseModel]] = field(default_factory=dict)
    upgrades: Mapping[int, Upgrade] = field(default_factory=dict)
    description: str = ""

    @property
    def fields(self) -> Mapping[str, tuple[str, ...]]:
        """Entry kind (``"frame"``, ``"marker"``, ...) -> the field names an entry of that kind may have."""
        return {kind: model_fields_of(m) for kind, m in self.entries.items()}

    @property
    def required(self) -> Mapping[str, tuple[str, ...]]:
        """Entry kind -> the fields an entry of that kind must have."""
        return {kind: required_fields_of(m) for kind, m in self.entries.items()}

    @property
    def short_name(self) -> str:
        """The name without the ``robosight.`` prefix (``poses``)."""
        return self.name.removeprefix("robosight.")
