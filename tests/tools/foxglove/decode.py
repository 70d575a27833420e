"""Decoding what binswarm sends Foxglove, for the tests: protobuf messages (the SDK's foxglove.*
schemas) as plain dicts in the shape of the official JSON schemas (timestamps {sec, nsec},
enums as integers, bytes as bytes), and the JSON ones as they are."""

from __future__ import annotations

import base64
import json
from typing import Any

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

TIME_TYPES = ("google.protobuf.Timestamp", "google.protobuf.Duration")
NUMPY_OF = {1: np.uint8, 2: np.int8, 3: "<u2", 4: "<i2", 5: "<u4", 6: "<i4", 7: "<f4", 8: "<f8"}
_CLASSES: dict[tuple[str, bytes], Any] = {}


def message_class(name: str, schema: bytes) -> Any:
    """The protobuf class of ``name`` from a FileDescriptorSet (an MCAP schema's or an advertised one's data)."""
    key = (name, schema)
    if key not in _CLASSES:
        fds = descriptor_pb2.FileDescriptorSet.FromString(schema)
        pool = descriptor_pool.DescriptorPool()
        for fd in fds.file:
            pool.Add(fd)
        _CLASSES[key] = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    return _CLASSES[key]


def as_dict(msg: Any) -> dict[str, Any]:
    """Every field of ``msg`` (set or not), nested messages as dicts."""
    out: dict[str, Any] = {}
    for f in msg.DESCRIPTOR.fields:
        value = getattr(msg, f.name)
        sub = f.message_type
        if sub is not None and sub.full_name in TIME_TYPES:
            conv = lambda v: {"sec": v.seconds, "nsec": v.nanos}  # noqa: E731
        elif sub is not None:
            conv = as_dict
        else:
            conv = lambda v: v  # noqa: E731
        repeated = f.is_repeated if hasattr(f, "is_repeated") else f.label == f.LABEL_REPEATED
        out[f.name] = [conv(v) for v in value] if repeated else conv(value)
    return out


def decode(schema_name: str, schema_encoding: str, message_encoding: str, schema: bytes, data: bytes) -> dict:
    if message_encoding == "json":
        return json.loads(data)
    assert (schema_encoding, message_encoding) == ("protobuf", "protobuf"), (schema_encoding, message_encoding)
    return as_dict(message_class(schema_name, schema).FromString(data))


def decode_advertised(channel: Any, data: bytes) -> dict:
    """A message received over WebSocket, with its advertised channel (schema in base64 for protobuf)."""
    schema = base64.b64decode(channel.schema) if channel.schema_encoding == "protobuf" else channel.schema.encode()
    return decode(channel.schema_name, channel.schema_encoding or "", channel.encoding, schema, data)


def decode_grid(msg: dict, field: str) -> np.ndarray:
    """A Grid field as an HxW array in map orientation (row 0 at the top)."""
    data = msg["data"]
    w, stride, cell = msg["column_count"], msg["row_stride"], msg["cell_stride"]
    assert stride == w * cell and len(data) % stride == 0
    h = len(data) // stride
    (f,) = [f for f in msg["fields"] if f["name"] == field]
    dt = np.dtype(NUMPY_OF[f["type"]])
    raw = np.frombuffer(data, np.uint8).reshape(h, w, cell)[:, :, f["offset"]:f["offset"] + dt.itemsize]
    return np.flipud(np.ascontiguousarray(raw).view(dt).reshape(h, w))
