"""Cyclone DDS types for ROS 2 messages, generated from the type store's field definitions
(:mod:`.msgdefs`), named as a ROS 2 node with rmw_cyclonedds names them: type
``pkg::msg::dds_::Name_``, topic ``rt/<topic>`` (docs/ros2.md "Wire compatibility").

:func:`idl_type` builds (once) an ``IdlStruct`` dataclass per message type; its CDR bytes equal
rosbags' ROS 2 serialization of the same message (tests/ros2/test_wire.py, every type).
:func:`to_idl` / :func:`from_idl` convert between rosbags' message objects and these.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from synsimplex.ros2.msgdefs import typestore

_BASE = {
    "bool": bool, "float32": "float32", "float64": "float64", "int8": "int8", "uint8": "uint8", "int16": "int16",
    "uint16": "uint16", "int32": "int32", "uint32": "uint32", "int64": "int64", "uint64": "uint64",
    "byte": "byte", "char": "uint8", "string": str,
}


def dds_type_name(ros_name: str) -> str:
    """``sensor_msgs/msg/PointCloud2`` → ``sensor_msgs::msg::dds_::PointCloud2_`` (rmw_cyclonedds)."""
    pkg, kind, name = ros_name.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def dds_topic_name(topic: str) -> str:
    """ROS 2 topic ``/a/b`` → DDS topic ``rt/a/b``."""
    return "rt/" + topic.lstrip("/")


def _base_type(name: str, bound: int) -> Any:
    from cyclonedds.idl import types

    if name == "string":
        return types.bounded_str[bound] if bound else str
    t = _BASE[name]
    return getattr(types, t) if isinstance(t, str) else t


def _field_type(desc: tuple) -> Any:
    from cyclonedds.idl import types

    kind, detail = desc
    kind = int(kind)
    if kind == 1:  # BASE
        return _base_type(*detail)
    if kind == 2:  # NAME
        return idl_type(detail)
    inner, n = detail
    inner_t = _field_type(inner)
    if kind == 3:  # ARRAY
        return types.array[inner_t, n]
    return types.sequence[inner_t, n] if n else types.sequence[inner_t]  # SEQUENCE


@functools.lru_cache(maxsize=None)
def idl_type(ros_name: str) -> type:
    """The ``IdlStruct`` class of a ROS 2 message type (built once)."""
    from cyclonedds.idl import make_idl_struct

    _consts, fields = typestore().fielddefs[ros_name]
    annotations = {fname: _field_type(desc) for fname, desc in fields}
    cls = make_idl_struct(ros_name.split("/")[-1], dds_type_name(ros_name), annotations)
    cls.ros_name = ros_name
    return cls


def _is_bytes_field(desc: tuple) -> bool:
    kind, detail = desc
    return int(kind) in (3, 4) and int(detail[0][0]) == 1 and detail[0][1][0] in ("uint8", "byte", "char")


def to_idl(msg: Any, ros_name: str) -> Any:
    """A rosbags message object → the :func:`idl_type` instance with the same values."""
    cls = idl_type(ros_name)
    _consts, fields = typestore().fielddefs[ros_name]
    kw = {}
    for fname, desc in fields:
        kw[fname] = _value_to_idl(getattr(msg, fname), desc)
    return cls(**kw)


def _value_to_idl(value: Any, desc: tuple) -> Any:
    kind, detail = desc
    kind = int(kind)
    if kind == 1:
        return value
    if kind == 2:
        return to_idl(value, detail)
    inner = detail[0]
    if int(inner[0]) == 2:
        return [to_idl(v, inner[1]) for v in value]
    return np.asarray(value).tolist() if isinstance(value, np.ndarray) else list(value)


def from_idl(obj: Any, ros_name: str) -> Any:
    """An :func:`idl_type` instance → rosbags' message object (numeric arrays as numpy)."""
    store = typestore()
    cls = store.types[ros_name]
    _consts, fields = store.fielddefs[ros_name]
    kw = {}
    for fname, desc in fields:
        kw[fname] = _value_from_idl(getattr(obj, fname), desc)
    return cls(**kw)


_NP = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "float32": np.float32, "float64": np.float64,
       "int8": np.int8, "uint8": np.uint8, "int16": np.int16, "uint16": np.uint16, "int32": np.int32,
       "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64}


def _value_from_idl(value: Any, desc: tuple) -> Any:
    kind, detail = desc
    kind = int(kind)
    if kind == 1:
        return value
    if kind == 2:
        return from_idl(value, detail)
    inner = detail[0]
    if int(inner[0]) == 2:
        return [from_idl(v, inner[1]) for v in value]
    base = inner[1][0]
    if base == "string":
        return list(value)
    if isinstance(value, (bytes, bytearray, memoryview)):  # the binding reads uint8 arrays as bytes
        return np.frombuffer(bytes(value), dtype=_NP[base]).copy()
    return np.asarray(value, dtype=_NP[base])


__all__ = ["dds_topic_name", "dds_type_name", "from_idl", "idl_type", "to_idl"]
