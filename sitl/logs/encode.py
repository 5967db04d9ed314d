"""Message encoding of the flight log, derived from the one schema (logformat.schema).

JSON: compact, strict (NaN/inf -> null), floats printed with 17 significant digits (``%.17g`` identifies every
binary64 exactly, and is about twice as fast as repr). Per sample topic a fast encoder is generated from the
topic's field list (a fixed template filled by one ``%``); a sample with a non-finite or unusual value goes to
the general encoder (a dict through :func:`dumps`). Protobuf: Foxglove's well-known schemas, schema data =
the FileDescriptorSet of the message's .proto and its dependencies, dependencies first.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

from logformat.protobuf import file_descriptor_set  # noqa: F401 (re-exported for the writer)
from logformat.schema import (
    BOOL,
    FLOAT,
    FLOAT_KINDS,
    INT,
    OBJECT,
    SAMPLE_TOPICS,
    STR,
    Field,
    JsonTopic,
    json_schema,
)

_ENCODE = json.JSONEncoder(allow_nan=False, separators=(",", ":")).encode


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
    """Compact strict JSON (floats by repr, exact round trip); NaN/inf become null, bytes lists of ints."""
    try:
        return _ENCODE(obj).encode()
    except (ValueError, TypeError):
        return _ENCODE(clean(obj)).encode()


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
_BOOL = {True: "true", False: "false"}
_JSTR: dict[str, str] = {}


def _jstr(text: str) -> str:
    out = _JSTR.get(text)
    if out is None:
        out = json.dumps(str(text))
        if len(_JSTR) < 256:
            _JSTR[text] = out
    return out


def _obj(value: Any) -> str:
    return _ENCODE(value) if value else "{}"


def _float_exprs(f: Field) -> list[str]:
    n = FLOAT_KINDS[f.kind]
    if f.derive is not None:
        op, a = f.derive[0], f.derive[1]
        if op == "sub":
            return [f"s.{a}[{i}] - s.{f.derive[2]}[{i}]" for i in range(n)]
        if op == "scale":
            return [f"s.{a}[{i}] * {f.derive[2]!r}" for i in range(n)]
        raise ValueError(f"{f.key}: unknown derivation {op!r}")
    name = f.attr if f.attr is not None else f.key
    return [f"s.{name}"] if f.kind == FLOAT else [f"s.{name}[{i}]" for i in range(n)]


def _value(s: Any, f: Field) -> Any:
    if f.derive is not None:
        op, a, b = f.derive
        va = getattr(s, a)
        if op == "sub":
            return [x - y for x, y in zip(va, getattr(s, b), strict=True)]
        return [x * b for x in va]
    return getattr(s, f.attr if f.attr is not None else f.key)


def _compile(topic: JsonTopic) -> Callable[[Any], bytes]:
    """The topic's encoder: fast template path, general path for anything the template cannot take."""
    floats = [f for f in topic.fields if f.kind in FLOAT_KINDS]
    others = [f for f in topic.fields if f.kind not in FLOAT_KINDS]
    parts: list[str] = []
    for f in floats:
        n = FLOAT_KINDS[f.kind]
        parts.append(f'"{f.key}":' + ("%.17g" if f.kind == FLOAT else "[" + ",".join(["%.17g"] * n) + "]"))
    args: list[str] = []
    for f in others:
        parts.append(f'"{f.key}":' + ("%d" if f.kind == INT else "%s"))
        a = f"s.{f.attr if f.attr is not None else f.key}"
        args.append({INT: f"int({a})", STR: f"_jstr({a})", BOOL: f"_BOOL[bool({a})]", OBJECT: f"_obj({a})"}[f.kind])
    template = "{" + ",".join(parts) + "}"
    fexprs = [e for f in floats for e in _float_exprs(f)]
    src = (f"def fast(s):\n    v = ({', '.join(fexprs)},)\n"
           f"    if not _isfinite(sum(v)):\n        return None\n"
           f"    return (_T % (*v, {', '.join(args)})).encode()\n")
    env: dict[str, Any] = {"_T": template, "_isfinite": math.isfinite, "_jstr": _jstr, "_BOOL": _BOOL,
                           "_obj": _obj}
    exec(compile(src, f"<log encoder {topic.topic}>", "exec"), env)  # noqa: S102 - source built from the schema
    fast = env["fast"]
    fields = topic.fields

    def encode(s: Any) -> bytes:
        try:
            out = fast(s)
        except (TypeError, ValueError, OverflowError, KeyError):
            out = None
        if out is None:
            out = dumps({f.key: _value(s, f) for f in fields})
        return out

    return encode


def _optional_check(topic: JsonTopic) -> Callable[[Any], bool] | None:
    if not topic.optional:
        return None
    names = [f.attr for f in topic.fields if f.attr not in (None, "t_s")]
    return lambda s: all(getattr(s, a) is not None for a in names)


ENCODERS: tuple[tuple[JsonTopic, Callable[[Any], bytes], Callable[[Any], bool] | None], ...] = tuple(
    (t, _compile(t), _optional_check(t)) for t in SAMPLE_TOPICS)


def encode_sample(s: Any) -> list[tuple[str, bytes]]:
    """(topic, JSON) for every sample topic this sample has (optional topics skipped when their fields are
    None)."""
    return [(t.topic, enc(s)) for t, enc, present in ENCODERS if present is None or present(s)]
