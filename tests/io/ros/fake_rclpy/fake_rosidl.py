"""Message classes shaped like the ones rosidl_generator_py makes for ROS 2, built from the ROS 2 Humble
definitions in rosbags' typestore (vision_msgs from robosight's Humble ``.msg`` text).

What is copied from the generated classes (Humble): one class per message in ``<pkg>.msg``; ``__slots__``
of ``_<field>``; ``get_fields_and_field_types()`` with rosidl's IDL type names (``double``, ``float``,
``boolean``, ``octet``, ``uint32``, ``string``, ``std_msgs/Header``, ``sequence<uint8>``, ``double[9]``,
``sequence<vision_msgs/Detection2D>``); keyword-only construction with defaults (0, 0.0, False, '',
nested instances, ``array.array`` for numeric sequences, ``numpy`` arrays for fixed numeric arrays,
lists otherwise); and setters that refuse what the generated ones refuse (an ``int`` for a ``double``,
a numpy integer for an ``int``, an ``array.array`` of the wrong typecode, a numpy array of the wrong
dtype or size, a message of the wrong class). Not copied: constants, ``__eq__`` details, ``SLOT_TYPES``,
the C type support (no serialization happens here).
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np

_IDL = {"bool": "boolean", "byte": "octet", "char": "uint8", "float32": "float", "float64": "double",
        "int8": "int8", "uint8": "uint8", "int16": "int16", "uint16": "uint16", "int32": "int32",
        "uint32": "uint32", "int64": "int64", "uint64": "uint64", "string": "string", "wstring": "wstring"}
#: numeric IDL type -> (array.array typecode, numpy dtype, range or None for floats)
_NUMERIC = {"float": ("f", np.float32, None), "double": ("d", np.float64, None),
            "int8": ("b", np.int8, (-2**7, 2**7)), "uint8": ("B", np.uint8, (0, 2**8)),
            "int16": ("h", np.int16, (-2**15, 2**15)), "uint16": ("H", np.uint16, (0, 2**16)),
            "int32": ("i", np.int32, (-2**31, 2**31)), "uint32": ("I", np.uint32, (0, 2**32)),
            "int64": ("q", np.int64, (-2**63, 2**63)), "uint64": ("Q", np.uint64, (0, 2**64))}


@lru_cache(maxsize=1)
def _store() -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from robosight.io.ros.vision_msgs import VISION_MSGS_DEFINITIONS

    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in VISION_MSGS_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def _idl(node: Any) -> str:
    kind, detail = node
    kind = int(kind)
    if kind == 1:  # BASE
        name, bound = detail
        return f"{_IDL[name]}<{bound}>" if name == "string" and bound else _IDL[name]
    if kind == 2:  # NAME: pkg/msg/Name -> pkg/Name
        pkg, _, name = detail.split("/")
        return f"{pkg}/{name}"
    sub, n = detail
    if kind == 3:  # ARRAY
        return f"{_idl(sub)}[{n}]"
    return f"sequence<{_idl(sub)}>" if not n else f"sequence<{_idl(sub)}, {n}>"


def _split(kind: str) -> tuple[str, str, int | None]:
    """(container 'scalar'|'array'|'sequence', element type, size or bound)."""
    if kind.startswith("sequence<"):
        inner = kind[len("sequence<"):-1]
        elem, _, bound = inner.partition(", ")
        return "sequence", elem, int(bound) if bound else None
    if kind.endswith("]"):
        elem, _, n = kind[:-1].rpartition("[")
        return "array", elem, int(n)
    return "scalar", kind, None


def _scalar_ok(elem: str, v: Any) -> bool:
    if "/" in elem:
        return isinstance(v, message_class(elem))
    if elem == "boolean":
        return isinstance(v, bool)
    if elem.startswith("string"):
        return isinstance(v, str)
    if elem == "octet":
        return isinstance(v, bytes) and len(v) == 1
    _, _, rng = _NUMERIC[elem]
    if rng is None:
        return isinstance(v, float)
    return isinstance(v, int) and not isinstance(v, bool) and rng[0] <= v < rng[1]


def _default(kind: str) -> Any:
    box, elem, n = _split(kind)
    if box == "scalar":
        if "/" in elem:
            return message_class(elem)()
        if elem in ("boolean", "octet"):
            return False if elem == "boolean" else b"\x00"
        return "" if elem.startswith(("string", "wstring")) else (0.0 if _NUMERIC[elem][2] is None else 0)
    if elem in _NUMERIC:
        code, dtype, _ = _NUMERIC[elem]
        return array.array(code) if box == "sequence" else np.zeros(n, dtype)
    return [] if box == "sequence" else [_default(elem) for _ in range(n or 0)]


def _checked(name: str, kind: str, value: Any) -> Any:
    box, elem, n = _split(kind)
    if box == "scalar":
        if not _scalar_ok(elem, value):
            raise AssertionError(f"The '{name}' field must be of type '{kind}', got {type(value).__name__}")
        return value
    if elem in _NUMERIC:
        code, dtype, _ = _NUMERIC[elem]
        if box == "sequence" and isinstance(value, array.array):
            assert value.typecode == code, f"The '{name}' array.array() must have the type code of '{code}'"
            return value
        if box == "array" and isinstance(value, np.ndarray):
            assert value.dtype == dtype, f"The '{name}' numpy.ndarray() must have the dtype of '{np.dtype(dtype)}'"
            assert value.size == n, f"The '{name}' numpy.ndarray() must have a size of {n}"
            return value
    ok = isinstance(value, Sequence) and not isinstance(value, (str, bytes)) and \
        (box != "array" or len(value) == n) and (n is None or box != "sequence" or len(value) <= n) and \
        all(_scalar_ok(elem, v) for v in value)
    if not ok:
        raise AssertionError(f"The '{name}' field must be a set or sequence of '{elem}'"
                             + (f" with length {n}" if box == "array" else ""))
    if elem in _NUMERIC:
        code, dtype, _ = _NUMERIC[elem]
        return array.array(code, value) if box == "sequence" else np.array(value, dtype=dtype)
    return list(value)


class _Message:
    __slots__: tuple[str, ...] = ()
    _fields_and_field_types: dict[str, str] = {}

    @classmethod
    def get_fields_and_field_types(cls) -> dict[str, str]:
        return dict(cls._fields_and_field_types)

    def __init__(self, **kwargs: Any) -> None:
        unknown = set(kwargs) - set(self._fields_and_field_types)
        assert not unknown, f"Invalid arguments passed to constructor: {', '.join(sorted(unknown))}"
        for name, kind in self._fields_and_field_types.items():
            setattr(self, name, kwargs[name] if name in kwargs else _default(kind))

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return False
        for name in self._fields_and_field_types:
            a, b = getattr(self, name), getattr(other, name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    def __repr__(self) -> str:
        inner = ", ".join(f"{n}={getattr(self, n)!r}" for n in self._fields_and_field_types)
        return f"{type(self).__module__}.{type(self).__name__}({inner})"


def _prop(name: str, kind: str) -> property:
    slot = "_" + name

    def get(self: Any) -> Any:
        return getattr(self, slot)

    def put(self: Any, value: Any) -> None:
        object.__setattr__(self, slot, _checked(name, kind, value))

    return property(get, put)


@lru_cache(maxsize=None)
def message_class(kind: str) -> type:
    """The class of ``pkg/Name`` (or ``pkg/msg/Name``); one class object per type, as imports give."""
    parts = kind.split("/")
    pkg, name = parts[0], parts[-1]
    store = _store()
    key = f"{pkg}/msg/{name}"
    if key not in store.fielddefs:
        raise AttributeError(f"module '{pkg}.msg' has no attribute '{name}'")
    _, fields = store.fielddefs[key]
    types = {fname: _idl(node) for fname, node in fields}
    ns: dict[str, Any] = {"__slots__": tuple("_" + f for f in types), "_fields_and_field_types": types,
                          "__module__": f"{pkg}.msg", "__qualname__": name}
    ns.update({f: _prop(f, t) for f, t in types.items()})
    return type(name, (_Message,), ns)


def module_getattr(pkg: str) -> Any:
    """A module ``__getattr__`` (PEP 562) for ``<pkg>.msg``: ``from sensor_msgs.msg import Image``."""

    def __getattr__(name: str) -> type:
        if name.startswith("__"):
            raise AttributeError(name)
        return message_class(f"{pkg}/{name}")

    return __getattr__
