"""Protobuf schemas as MCAP wants them: the serialized FileDescriptorSet of a message type (writer and ground
recorder both register foxglove schemas this way)."""

from __future__ import annotations

from typing import Any

from google.protobuf import descriptor_pb2
from google.protobuf.descriptor import FileDescriptor


def file_descriptor_set(message_cls: Any) -> bytes:
    """Serialized FileDescriptorSet of a protobuf message class: its .proto file and every dependency,
    dependencies first (the order protoc writes with --include_imports)."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fd.CopyToProto(fds.file.add())

    add(message_cls.DESCRIPTOR.file)
    return fds.SerializeToString()
