"""Message encoding of the flight log, derived from the one schema (logformat.schema).

JSON: compact, strict (NaN/inf -> null), by orjson: floats printed shortest-round-trip (the digits of repr,
which identify every binary64 exactly). Per sample topic an encoder is generated from the topic's field list
(one dict expression handed to orjson, ~5x faster than the ``%.17g`` templates it replaced); a sample with an
unusual value (a wrong type, a key that is not a string) goes to the general encoder (:func:`dumps`).
Protobuf: Foxglove's well-known schemas, schema data = the FileDescriptorSet of the message's .proto and its
dependencies, dependencies first.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import orjson

from logformat.protobuf import file_descriptor_set  # noqa: F401 (re-exported for the writer)
from logformat.schema import (
    BOOL,
    FLOAT_KINDS,
    INT,
    OBJECT,
    SAMPLE_TOPICS,
    STR,
    Field,
    JsonTopic,
    json_schema,
)


def clean(value: Any) -> Any:
    """JSON-safe copy: non-finite floats -> None (null), bytes -> list of ints, tuples/sets -> lists,
    numpy scalars and arrays -> Python numbers and lists, anything else unknown -> str."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [clean(v) for v in value]
    if isinstance(value, (bytes, bytearray, memoryview)):
        return list(bytes(value))
    if hasattr(value, "tolist"):  # numpy scalar or array
        return clean(value.tolist())
    return str(value)


def dumps(obj: Any) -> bytes:
    """Compact strict JSON by orjson (floats shortest round trip, exact); NaN/inf become null, bytes lists of
    ints, numpy values Python numbers (through :func:`clean`)."""
    try:
        return orjson.dumps(obj)
    except TypeError:  # orjson.JSONEncodeError: bytes, numpy, sets, non-string keys, ...
        pass
    safe = clean(obj)
    try:
        return orjson.dumps(safe)
    except TypeError:  # an int beyond 64 bits: the standard library prints it
        return json.dumps(safe, allow_nan=False, separators=(",", ":")).encode()


def metadata_strings(data: dict[str, Any]) -> tuple[dict[str, str], list[str]]:
    """MCAP metadata values must be strings: strings stay as they are, anything else is JSON-encoded.

    Returns the string map and the keys that were JSON-encoded (stored in the record as "log_json_keys").
    """
    out: dict[str, str] = {}
    encoded: list[str] = []
    for key, value in data.items():
        if isinstance(value, str):
            out[str(key)] = value
        else:
            out[str(key)] = dumps(value).decode()
            encoded.append(str(key))
    return out, encoded


def foxglove_class(schema_name: str) -> Any:
    """foxglove.NAME -> the foxglove_schemas_protobuf message class."""
    import importlib

    name = schema_name.split(".", 1)[1]
    return getattr(importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2"), name)


def mavlink_schema(msg: Any) -> bytes:
    """JSON Schema of a pymavlink message's to_dict(), from its field names and types."""
    props: dict[str, Any] = {"mavpackettype": {"type": "string"}}
    names = list(getattr(msg, "fieldnames", []) or [])
    types = list(getattr(msg, "fieldtypes", []) or [])
    lengths = list(getattr(msg, "array_lengths", []) or [])
    for i, name in enumerate(names):
        ftype = types[i] if i < len(types) else ""
        alen = lengths[i] if i < len(lengths) else 0
        if ftype == "char":
            item: dict[str, Any] = {"type": "string"}
        elif ftype in ("float", "double"):
            item = {"type": ["number", "null"]}
        else:
            item = {"type": "integer"}
        props[name] = item if (alen == 0 or ftype == "char") else {"type": "array", "items": item}
    doc = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": f"mavlink.{msg.get_type()}",
           "type": "object", "properties": props}
    return json.dumps(doc, separators=(",", ":")).encode()


def topic_schema(topic: JsonTopic) -> bytes:
    return json_schema(topic.schema_name, topic.fields)


# ------------------------------------------------------------------------------------------ sample encoders
_OPT = orjson.OPT_SERIALIZE_NUMPY  # numpy scalars and C-contiguous 1-D arrays as plain numbers


def _value(s: Any, f: Field) -> Any:
    if f.derive is not None:
        op, a, b = f.derive
        va = getattr(s, a)
        if op == "sub":
            return [x - y for x, y in zip(va, getattr(s, b), strict=True)]
        return [x * b for x in va]
    return getattr(s, f.attr if f.attr is not None else f.key)


def _expr(f: Field) -> str:
    """The Python expression of the field's JSON value, for the generated encoder."""
    if f.derive is not None:
        n = FLOAT_KINDS[f.kind]
        op, a = f.derive[0], f.derive[1]
        if op == "sub":
            return "[" + ", ".join(f"s.{a}[{i}] - s.{f.derive[2]}[{i}]" for i in range(n)) + "]"
        if op == "scale":
            return "[" + ", ".join(f"s.{a}[{i}] * {f.derive[2]!r}" for i in range(n)) + "]"
        raise ValueError(f"{f.key}: unknown derivation {op!r}")
    a = f"s.{f.attr if f.attr is not None else f.key}"
    return {INT: f"int({a})", STR: f"str({a})", BOOL: f"bool({a})", OBJECT: f"({a} or {{}})"}.get(f.kind, a)


def _compile(topic: JsonTopic) -> Callable[[Any], bytes]:
    """The topic's encoder: a generated function builds the field dict for orjson in one expression; anything
    it cannot take (a wrong type, a non-string key, an int beyond 64 bits) goes to the general path."""
    src = ("def fast(s):\n    return _dumps({" + ", ".join(f"{f.key!r}: {_expr(f)}" for f in topic.fields)
           + "}, option=_OPT)\n")
    env: dict[str, Any] = {"_dumps": orjson.dumps, "_OPT": _OPT}
    exec(compile(src, f"<log encoder {topic.topic}>", "exec"), env)  # noqa: S102 - source built from the schema
    fast = env["fast"]
    fields = topic.fields

    def encode(s: Any) -> bytes:
        try:
            return fast(s)
        except (TypeError, ValueError, OverflowError, KeyError, IndexError, AttributeError):
            return dumps({f.key: _value(s, f) for f in fields})

    return encode


def _optional_check(topic: JsonTopic) -> Callable[[Any], bool] | None:
    if not topic.optional:
        return None
    names = [f.attr for f in topic.fields if f.attr not in (None, "t_s")]
    src = "def present(s):\n    return " + " and ".join(f"s.{a} is not None" for a in names) + "\n"
    env: dict[str, Any] = {}
    exec(compile(src, f"<log presence {topic.topic}>", "exec"), env)  # noqa: S102 - source built from the schema
    return env["present"]


ENCODERS: tuple[tuple[JsonTopic, Callable[[Any], bytes], Callable[[Any], bool] | None], ...] = tuple(
    (t, _compile(t), _optional_check(t)) for t in SAMPLE_TOPICS)


def encode_sample(s: Any) -> list[tuple[str, bytes]]:
    """(topic, JSON) for every sample topic this sample has (optional topics skipped when their fields are
    None)."""
    return [(t.topic, enc(s)) for t, enc, present in ENCODERS if present is None or present(s)]
