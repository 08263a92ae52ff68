"""Load and save a :class:`~robosight.camera.CameraModel`: OpenCV YAML, ROS camera_info YAML, JSON.

Three flavours, one set of field names:

``opencv``
    OpenCV ``FileStorage`` YAML, as written by OpenCV's calibration samples (``image_width``,
    ``image_height``, ``camera_matrix`` and ``distortion_coefficients`` as ``!!opencv-matrix``), read
    and written with :class:`cv2.FileStorage`. We add ``model`` (``pinhole`` or ``fisheye``).
``ros``
    ROS ``camera_info`` YAML in the ``camera_calibration_parsers`` layout (``camera_name``,
    ``camera_matrix``/``distortion_coefficients``/``rectification_matrix``/``projection_matrix`` as
    ``{rows, cols, data}``, ``distortion_model`` = ``plumb_bob``, ``rational_polynomial`` or
    ``equidistant``; ``equidistant`` is our ``fisheye``).
``json``
    Our own schema: ``camera_matrix`` is a 3x3 nested list, ``distortion_coefficients`` a list.

Every file written records ``robosight_format_version`` (``format_version`` in JSON) and ``units``
(``camera_matrix`` and the image size in pixels, distortion coefficients dimensionless); files from
OpenCV or ROS tools, which have neither, load as well. :func:`load_camera` detects the flavour from the
content, never from the file name.

Distortion coefficients are in OpenCV's order (see :data:`~robosight.camera.DISTORTION_LENGTHS`). ROS
defines no model name for OpenCV's 12- and 14-coefficient (thin-prism, tilted) models; they are written
as ``rational_polynomial`` with all coefficients, which ROS' ``image_geometry`` passes to OpenCV unchanged.

Reading checks every number (the ranges are :data:`robosight.checks.NUMBERS`' ``fx``, ``fy``, ``cx``,
``cy``, ``width``, ``height``, applied by :class:`~robosight.camera.CameraModel`): NaN or infinity in any
matrix, a focal length <= 0, a principal point more than one image size outside the image, an image size
of 0 or above 65535 px, a distortion vector of a length the model does not know, or nesting deeper than
:data:`MAX_NESTING` levels is a :class:`~robosight.errors.CameraFileError` naming the file and the field.
Writing is atomic (:func:`robosight.files.atomic_write`): a failed write (a full disk) leaves the old
file as it was.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from robosight.camera.model import CameraModel
from robosight.checks import check_number
from robosight.errors import CameraFileError, InputError, ParameterError
from robosight.fileformat import (
    Fields,
    check_units,
    check_version,
    dump_yaml,
    load_yaml_mapping,
    short_repr,
    write_text_atomic,
)
from robosight.files import check_writable

CameraFileFlavour = Literal["opencv", "ros", "json"]

#: The newest file format version this code reads, and the one it writes.
FORMAT_VERSION = 1

FLAVOURS: tuple[str, ...] = ("opencv", "ros", "json")

#: Deepest nesting of mappings and lists a camera file may have (real ones have 3 levels); deeper is a
#: :class:`CameraFileError`, not a RecursionError.
MAX_NESTING = 16

#: What ``units`` records in every file written; on reading, a ``units`` entry that disagrees is an error.
UNITS: dict[str, str] = {
    "camera_matrix": "pixels",
    "image_width": "pixels",
    "image_height": "pixels",
    "distortion_coefficients": "dimensionless",
}

# Field names accepted on reading, first is the one we write. The camelCase and short forms are
# what OpenCV samples and hand-written files use.
_K_FIELDS = ("camera_matrix", "cameraMatrix")
_DIST_FIELDS = ("distortion_coefficients", "dist_coeffs", "distCoeffs")
_VERSION_FIELDS = ("robosight_format_version", "format_version")
_PIXELS = "an integer number of pixels"

# Model names in files -> CameraModel.model. ROS: sensor_msgs/distortion_models; "kannala_brandt" is the
# same equidistant (theta-polynomial) model under the name some drivers use.
_MODEL_NAMES = {
    "pinhole": "pinhole",
    "plumb_bob": "pinhole",
    "rational_polynomial": "pinhole",
    "fisheye": "fisheye",
    "equidistant": "fisheye",
    "kannala_brandt": "fisheye",
}


# ----- public API ------------------------------------------------------------------------------------
def load_camera(path: str | Path, *, image_size: tuple[int, int] | None = None) -> CameraModel:
    """Read a camera model from an OpenCV FileStorage YAML, ROS camera_info YAML or JSON file.

    The flavour is detected from the content. ``image_size`` ``(width, height)`` in pixels fills in the
    size for files that do not record it (OpenCV's sample ``camera_params.yml`` does not); when the file
    does record it, the two must agree.

    Raises :class:`~robosight.errors.InputError` if ``path`` does not exist or cannot be read, and
    :class:`~robosight.errors.CameraFileError` (naming the file and the field) if the content is
    unparseable, a field is missing, non-numeric or inconsistent (wrong matrix shape, ``rows``/``cols``
    not matching ``data``, non-positive focal length, a distortion length or model the camera model does
    not know), or the file's format version is newer than :data:`FORMAT_VERSION`.

    >>> import tempfile, pathlib
    >>> cam = CameraModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480, dist=[-0.2, 0.05, 0, 0, 0])
    >>> path = save_camera(cam, pathlib.Path(tempfile.mkdtemp()) / "camera.yaml")  # OpenCV YAML
    >>> back = load_camera(path)
    >>> back == cam, back.size, back.dist.tolist()
    (True, (640, 480), [-0.2, 0.05, 0.0, 0.0, 0.0])
    """
    p = Path(path)
    size = _check_image_size(image_size)
    text = _read_text(p)
    data = _parse(p, text)
    return _camera_from_fields(p, data, size)


def save_camera(
    camera: CameraModel,
    path: str | Path,
    flavour: CameraFileFlavour = "opencv",
    *,
    camera_name: str = "camera",
    overwrite: bool = False,
) -> Path:
    """Write ``camera`` to ``path`` as ``flavour`` (``"opencv"``, ``"ros"`` or ``"json"``); return the path.

    Atomically (:func:`robosight.files.atomic_write`: a temporary file in the same folder, fsynced, then
    moved over ``path``), so a failed write leaves an existing file as it was. An existing file is
    replaced only with ``overwrite=True``; otherwise it is an :class:`~robosight.files.OutputExistsError`,
    raised before anything is written. ``camera_name`` is
    used by the ``ros`` flavour only (its ``camera_name`` field). The file records
    ``robosight_format_version`` / ``format_version`` and ``units``.

    Raises :class:`~robosight.errors.InputError` on an unknown flavour, a ``camera`` that is not a
    :class:`CameraModel`, a missing parent folder, a ``path`` that is a folder, or a failed write.

    >>> import tempfile, pathlib
    >>> cam = CameraModel.from_intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    >>> path = save_camera(cam, pathlib.Path(tempfile.mkdtemp()) / "info.yaml", "ros", camera_name="front")
    >>> "camera_name: front" in path.read_text(), load_camera(path) == cam
    (True, True)
    >>> save_camera(cam, path, "ros")  # an existing file is kept unless overwrite=True
    Traceback (most recent call last):
    ...
    robosight.files.OutputExistsError: ...
    """
    if not isinstance(camera, CameraModel):
        raise InputError(f"save_camera needs a CameraModel, got {type(camera).__name__}")
    if flavour not in FLAVOURS:
        raise InputError(f"unknown camera file flavour {flavour!r} (valid: {', '.join(FLAVOURS)})")
    if not isinstance(camera_name, str) or not camera_name:
        raise InputError(f"camera_name must be a non-empty string, got {camera_name!r}")
    p = check_writable(path, overwrite=bool(overwrite))
    if flavour == "opencv":
        text = _opencv_text(camera)
    elif flavour == "ros":
        text = _ros_text(camera, camera_name)
    else:
        text = _json_text(camera)
    return write_text_atomic(p, text, "camera file", bool(overwrite))


# ----- writing ---------------------------------------------------------------------------------------
def rectified_camera_matrix(camera: CameraModel) -> NDArray[np.float64]:
    """The 3x3 camera matrix ``K'`` of the rectified (undistorted) image, pixels: what a ROS
    ``CameraInfo`` carries as ``P = [K' | 0]`` for a monocular camera.

    Chosen as ROS' ``camera_calibration`` chooses it (``alpha = 0``: every pixel of the rectified image is
    valid, none black): :func:`cv2.getOptimalNewCameraMatrix` for the pinhole model,
    :func:`cv2.fisheye.estimateNewCameraMatrixForUndistortRectify` (``balance = 0``, ``R = I``) for the
    fisheye model. A camera without distortion gives ``K`` itself (exactly).
    """
    if not camera.has_distortion:
        return np.array(camera.K, dtype=np.float64)
    K = np.ascontiguousarray(camera.K, dtype=np.float64)
    if camera.model == "fisheye":
        new_k = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(
            K, camera.dist.reshape(4, 1), camera.size, np.eye(3), balance=0.0
        )
    else:
        new_k, _ = cv2.getOptimalNewCameraMatrix(K, camera.dist_for_opencv(), camera.size, 0.0)
    out = np.array(new_k, dtype=np.float64).reshape(3, 3)
    out[2] = [0.0, 0.0, 1.0]
    return out


def _opencv_text(camera: CameraModel) -> str:
    fs = cv2.FileStorage(
        ".yml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_YAML
    )
    fs.write("robosight_format_version", FORMAT_VERSION)
    fs.startWriteStruct("units", cv2.FileNode_MAP)
    for name, unit in UNITS.items():
        fs.write(name, unit)
    fs.endWriteStruct()
    fs.write("model", camera.model)
    fs.write("image_width", camera.width)
    fs.write("image_height", camera.height)
    fs.write("camera_matrix", np.ascontiguousarray(camera.K))
    fs.write("distortion_coefficients", np.ascontiguousarray(camera.dist.reshape(1, -1)))
    return fs.releaseAndGetString()


def _ros_text(camera: CameraModel, camera_name: str) -> str:
    if camera.model == "fisheye":
        model = "equidistant"
    else:
        model = "plumb_bob" if camera.dist.size <= 5 else "rational_polynomial"
    # A monocular camera: no rectification (R = I) and P = [K' | 0], K' the camera matrix of the
    # rectified image (see rectified_camera_matrix). ROS consumers use K and D for raw images and P for
    # rectified ones (image_proc, image_geometry's rectifyImage and project3dToPixel).
    p = np.hstack([rectified_camera_matrix(camera), np.zeros((3, 1))])
    doc = {
        "robosight_format_version": FORMAT_VERSION,
        "units": dict(UNITS),
        "image_width": camera.width,
        "image_height": camera.height,
        "camera_name": camera_name,
        "camera_matrix": _ros_matrix(camera.K),
        "distortion_model": model,
        "distortion_coefficients": _ros_matrix(camera.dist.reshape(1, -1)),
        "rectification_matrix": _ros_matrix(np.eye(3)),
        "projection_matrix": _ros_matrix(p),
    }
    # Nested maps in block style, lists of numbers inline, as ROS writes them.
    return dump_yaml(doc)


def _ros_matrix(m: NDArray[np.float64]) -> dict[str, Any]:
    return {"rows": int(m.shape[0]), "cols": int(m.shape[1]), "data": [float(x) for x in m.ravel()]}


def _json_text(camera: CameraModel) -> str:
    doc = {
        "format_version": FORMAT_VERSION,
        "units": dict(UNITS),
        "model": camera.model,
        "image_width": camera.width,
        "image_height": camera.height,
        "camera_matrix": camera.K.tolist(),
        "distortion_coefficients": camera.dist.tolist(),
    }
    # One line per field and per matrix row: readable, and diffs show which number changed.
    def dump(value: Any) -> str:
        return json.dumps(value, allow_nan=False)

    lines = []
    for key, value in doc.items():
        if key == "camera_matrix":
            text = "[\n    " + ",\n    ".join(dump(row) for row in value) + "\n  ]"
        else:
            text = dump(value)
        lines.append(f"  {dump(key)}: {text}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


# ----- reading: text -> dict -------------------------------------------------------------------------
def _check_image_size(image_size: tuple[int, int] | None) -> tuple[int, int] | None:
    """``(width, height)`` as ints in the ``width`` / ``height`` ranges of :data:`robosight.checks.NUMBERS`,
    or :class:`~robosight.errors.ParameterError` for ``image_size``."""
    if image_size is None:
        return None
    try:
        w, h = image_size
    except (TypeError, ValueError):
        raise ParameterError("image_size", f"must be (width, height), got {short_repr(image_size)}") from None
    for v in (w, h):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ParameterError("image_size", f"must be two integers (width, height), got {short_repr(image_size)}")
    try:
        return int(check_number("width", int(w))), int(check_number("height", int(h)))
    except ParameterError as exc:
        raise ParameterError("image_size", f"{exc.field} {exc.problem}") from None


def _read_text(path: Path) -> str:
    if not path.exists():
        raise InputError(f"camera file not found: {path}")
    if not path.is_file():
        raise InputError(f"camera file path is not a file: {path}")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read camera file {path}: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise CameraFileError(path, None, "not a text file (not UTF-8); expected YAML or JSON") from None
    if not text.strip():
        raise CameraFileError(path, None, "file is empty")
    return text


def _parse(path: Path, text: str) -> dict[str, Any]:
    head = text.lstrip()
    try:
        if head.startswith("%YAML") or "!!opencv-matrix" in text:
            data: Any = _parse_opencv(path, text)
        elif head.startswith("{"):
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise CameraFileError(path, None, f"not valid JSON: {exc}") from None
        else:
            data = load_yaml_mapping(path, text, "camera", CameraFileError)
    except RecursionError:  # the json and yaml parsers recurse once per level of nesting
        raise CameraFileError(path, None, f"nested too deeply (a camera file has at most {MAX_NESTING} levels)") from None
    _check_nesting(path, data)
    if not isinstance(data, dict):
        raise CameraFileError(
            path, None, f"expected a mapping of camera fields at the top level, got {type(data).__name__}"
        )
    return data


def _parse_opencv(path: Path, text: str) -> dict[str, Any]:
    added_lines = 0
    if not text.lstrip().startswith("%YAML"):
        text = "%YAML:1.0\n" + text  # FileStorage needs the header to recognise YAML in memory
        added_lines = 1
    fs = cv2.FileStorage()
    try:
        fs.open(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        root = fs.root()
        if not root.isMap():
            raise CameraFileError(path, None, "OpenCV FileStorage file holds no mapping of fields")
        return {key: _node_value(path, key, root.getNode(key)) for key in root.keys()}
    except cv2.error as exc:
        raise CameraFileError(
            path, None, f"not a readable OpenCV FileStorage YAML file ({_cv_error_detail(exc, added_lines)})"
        ) from None
    finally:
        fs.release()


def _node_value(path: Path, field: str, node: cv2.FileNode, depth: int = 1) -> Any:
    """FileNode -> plain Python (dict, list, str, int, float, None); matrices stay {rows, cols, dt, data}.
    :class:`CameraFileError` naming ``field`` (the top-level key) below :data:`MAX_NESTING` levels."""
    if (node.isMap() or node.isSeq()) and depth > MAX_NESTING:
        raise CameraFileError(path, field, f"nested deeper than {MAX_NESTING} levels")
    if node.isMap():
        return {key: _node_value(path, field, node.getNode(key), depth + 1) for key in node.keys()}
    if node.isSeq():
        return [_node_value(path, field, node.at(i), depth + 1) for i in range(node.size())]
    if node.isInt():
        return int(node.real())
    if node.isReal():
        return float(node.real())
    if node.isString():
        return node.string()
    return None


def _cv_error_detail(exc: cv2.error, added_lines: int) -> str:
    """The useful part of a cv2.error: ``line N: problem`` for parse errors, else the bare message."""
    msg = _one_line(str(exc))
    parse = re.search(r"in function '[^']*\((\d+)\): (.*)'$", msg)
    if parse:
        return f"line {int(parse.group(1)) - added_lines}: {parse.group(2)}"
    other = re.search(r"error: \([^)]*\) (.*)$", msg)
    return other.group(1) if other else msg


def _one_line(msg: str) -> str:
    return " ".join(msg.split())


def _check_nesting(path: Path, data: Any) -> None:
    """:class:`CameraFileError` naming the top-level field whose value nests deeper than
    :data:`MAX_NESTING` levels (iterative: no recursion however deep the data)."""
    if not isinstance(data, dict):
        return
    for key, value in data.items():
        stack = [(value, 2)]
        while stack:
            item, depth = stack.pop()
            if isinstance(item, (dict, list)):
                if depth > MAX_NESTING:
                    raise CameraFileError(path, str(key), f"nested deeper than {MAX_NESTING} levels")
                children = item.values() if isinstance(item, dict) else item
                stack.extend((child, depth + 1) for child in children)




# ----- reading: dict -> CameraModel ------------------------------------------------------------------
def _camera_from_fields(
    path: Path, data: dict[str, Any], image_size: tuple[int, int] | None
) -> CameraModel:
    # Files written by OpenCV or ROS tools record neither: version 1 layout, the units below, by definition.
    check_version(path, data, FORMAT_VERSION, required=False, keys=_VERSION_FIELDS, error=CameraFileError)
    check_units(path, data, UNITS, error=CameraFileError)
    model, model_field = _model(path, data)

    k_field, k_raw = _pick(path, data, _K_FIELDS, required=True)
    k = _matrix(path, k_field, k_raw)
    if not (k.shape == (3, 3) or (k.size == 9 and 1 in k.shape)):
        raise CameraFileError(path, k_field, f"must be a 3x3 matrix, got {k.shape[0]}x{k.shape[1]}")

    dist_field, dist_raw = _pick(path, data, _DIST_FIELDS, required=True)
    dist = _matrix(path, dist_field, dist_raw)
    if dist.size and 1 not in dist.shape:
        raise CameraFileError(
            path, dist_field, f"must be a 1xN or Nx1 vector, got {dist.shape[0]}x{dist.shape[1]}"
        )

    width, height = _size(path, data, image_size)

    for name, shape in (("rectification_matrix", (3, 3)), ("projection_matrix", (3, 4))):
        if name in data:  # ROS: not part of the model, but a malformed one means a broken file
            m = _matrix(path, name, data[name])
            if m.shape != shape:
                raise CameraFileError(
                    path, name, f"must be {shape[0]}x{shape[1]}, got {m.shape[0]}x{m.shape[1]}"
                )

    fields = {"K": k_field, "dist": dist_field, "width": "image_width", "height": "image_height"}
    fields["model"] = model_field or "model"
    try:
        return CameraModel(k.reshape(3, 3), dist.reshape(-1), width, height, model)  # type: ignore[arg-type]
    except ParameterError as exc:
        raise CameraFileError(path, fields.get(exc.field, exc.field), exc.problem) from None


def _pick(path: Path, data: dict[str, Any], names: tuple[str, ...], *, required: bool) -> tuple[str, Any]:
    key = Fields(path, data, error=CameraFileError).pick(names, required)
    return (names[0], None) if key is None else (key, data[key])


def _model(path: Path, data: dict[str, Any]) -> tuple[str, str | None]:
    """Model name and the field it came from; ``model``, ROS' ``distortion_model`` and OpenCV's
    ``fisheye_model`` (0/1, from its calibration tutorial) must agree where several are given."""
    found: list[tuple[str, str]] = []
    for name in ("model", "distortion_model"):
        if name in data:
            value = data[name]
            model = _MODEL_NAMES.get(value.strip().lower()) if isinstance(value, str) else None
            if model is None:
                raise CameraFileError(
                    path, name, f"unknown distortion model {short_repr(value)} (known: {', '.join(_MODEL_NAMES)})"
                )
            found.append((name, model))
    if "fisheye_model" in data:
        value = data["fisheye_model"]
        if isinstance(value, str) or value not in (0, 1):
            raise CameraFileError(path, "fisheye_model", f"must be 0 or 1, got {short_repr(value)}")
        found.append(("fisheye_model", "fisheye" if value else "pinhole"))
    if not found:
        return "pinhole", None
    first_field, first_model = found[0]
    for name, m in found[1:]:
        if m != first_model:
            raise CameraFileError(path, name, f"says {m}, but '{first_field}' says {first_model}")
    return first_model, first_field


def _size(path: Path, data: dict[str, Any], image_size: tuple[int, int] | None) -> tuple[int, int]:
    present = [n for n in ("image_width", "image_height") if n in data]
    if not present:
        if image_size is None:
            raise CameraFileError(
                path,
                "image_width",
                "missing (the file records no image size); pass image_size=(width, height) to load_camera",
            )
        return image_size
    if len(present) == 1:
        missing = "image_height" if present[0] == "image_width" else "image_width"
        raise CameraFileError(path, missing, f"missing (but '{present[0]}' is given)")
    f = Fields(path, data, error=CameraFileError)
    w, h = f.integer("image_width", what=_PIXELS), f.integer("image_height", what=_PIXELS)
    if image_size is not None and (w, h) != image_size:
        raise CameraFileError(
            path, "image_width", f"file records {w}x{h} pixels but image_size={image_size} was passed"
        )
    return w, h


def _matrix(path: Path, field: str, value: Any) -> NDArray[np.float64]:  # noqa: C901
    """A matrix field -> 2-D float array. Accepts ``{rows, cols, data}`` (ROS, OpenCV, OpenCV JSON), a
    nested list of rows, or a flat list (one row)."""
    rows = cols = None
    if isinstance(value, dict):
        if "data" not in value:
            raise CameraFileError(path, field, "matrix has no 'data' entry")
        if ("rows" in value) != ("cols" in value):
            raise CameraFileError(path, field, "matrix gives only one of 'rows' and 'cols'")
        if "rows" in value:
            m = Fields(path, value, field, CameraFileError)
            rows, cols = m.integer("rows"), m.integer("cols")
            if rows < 0 or cols < 0:
                raise CameraFileError(path, field, f"rows and cols must not be negative, got {rows}x{cols}")
        value = value["data"]
        if value is None:
            value = []
        if not isinstance(value, list) or any(isinstance(v, (list, dict)) for v in value):
            raise CameraFileError(path, field, f"'data' must be a flat list of numbers, got {short_repr(value)}")
    if not isinstance(value, list):
        raise CameraFileError(
            path, field, f"expected a matrix ({{rows, cols, data}} or a list of numbers), got {short_repr(value)}"
        )
    if value and all(isinstance(r, list) for r in value):
        lengths = {len(r) for r in value}
        if len(lengths) != 1:
            raise CameraFileError(path, field, "rows of the matrix have different lengths")
        flat = [x for r in value for x in r]
        shape = (len(value), lengths.pop())
    elif any(isinstance(r, (list, dict)) for r in value):
        raise CameraFileError(path, field, "mixes numbers and lists")
    else:
        flat = value
        shape = (1, len(value))
    for x in flat:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise CameraFileError(path, field, f"non-numeric value {short_repr(x)}")
    try:
        arr = np.array(flat, dtype=np.float64)
    except OverflowError:
        raise CameraFileError(path, field, "a value is too large for a 64-bit float") from None
    if not np.all(np.isfinite(arr)):
        bad = arr[~np.isfinite(arr)][0]
        raise CameraFileError(path, field, f"non-finite value {bad}; every entry must be a finite number")
    if rows is not None and cols is not None:
        if rows * cols != arr.size:
            raise CameraFileError(
                path, field, f"rows x cols = {rows}x{cols} = {rows * cols} entries, but data has {arr.size}"
            )
        shape = (rows, cols)
    return arr.reshape(shape)
