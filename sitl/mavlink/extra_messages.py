"""MAVLink messages that pymavlink's bundled dialect lacks but PX4, MAVSDK and QGroundControl use.

COMPONENT_INFORMATION (395, CRC extra 0) and COMPONENT_METADATA (397, CRC extra 182), as in MAVLink's
common.xml / development.xml: their CRC extras were computed with pymavlink's own generator (mavparse) from
those definitions. `register()` adds them to the dialect's decoder map, so pymavlink on either side parses them.
"""

from __future__ import annotations

import struct

from sitl.mavlink.links import mavlink

M = mavlink
MSG_ID_COMPONENT_INFORMATION = 395
MSG_ID_COMPONENT_METADATA = 397


def _text(raw) -> str:
    return raw.split(b"\0", 1)[0].decode("utf-8", errors="replace") if isinstance(raw, bytes) else str(raw)


def _raw(v) -> bytes:
    return v if isinstance(v, bytes) else str(v).encode()


class ComponentMetadataMessage(M.MAVLink_message):
    id = MSG_ID_COMPONENT_METADATA
    msgname = "COMPONENT_METADATA"
    fieldnames = ["time_boot_ms", "file_crc", "uri"]
    ordered_fieldnames = ["time_boot_ms", "file_crc", "uri"]
    fieldtypes = ["uint32_t", "uint32_t", "char"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {"time_boot_ms": "ms"}
    native_format = bytearray(b"<IIc")
    orders = [0, 1, 2]
    lengths = [1, 1, 1]
    array_lengths = [0, 0, 100]
    crc_extra = 182
    unpacker = struct.Struct("<II100s")
    instance_field = None
    instance_offset = -1

    def __init__(self, time_boot_ms: int, file_crc: int, uri) -> None:
        M.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = None
        self._instance_offset = -1
        self.time_boot_ms, self.file_crc = time_boot_ms, file_crc
        self._uri_raw = _raw(uri)
        self.uri = _text(self._uri_raw)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self.crc_extra, self.unpacker.pack(self.time_boot_ms, self.file_crc, self._uri_raw),
                          force_mavlink1=force_mavlink1)


class ComponentInformationMessage(M.MAVLink_message):
    id = MSG_ID_COMPONENT_INFORMATION
    msgname = "COMPONENT_INFORMATION"
    fieldnames = ["time_boot_ms", "general_metadata_file_crc", "general_metadata_uri",
                  "peripherals_metadata_file_crc", "peripherals_metadata_uri"]
    ordered_fieldnames = ["time_boot_ms", "general_metadata_file_crc", "peripherals_metadata_file_crc",
                          "general_metadata_uri", "peripherals_metadata_uri"]
    fieldtypes = ["uint32_t", "uint32_t", "char", "uint32_t", "char"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {"time_boot_ms": "ms"}
    native_format = bytearray(b"<IIIcc")
    orders = [0, 1, 3, 2, 4]
    lengths = [1, 1, 1, 1, 1]
    array_lengths = [0, 0, 0, 100, 100]
    crc_extra = 0
    unpacker = struct.Struct("<III100s100s")
    instance_field = None
    instance_offset = -1

    def __init__(self, time_boot_ms: int, general_metadata_file_crc: int, general_metadata_uri,
                 peripherals_metadata_file_crc: int = 0, peripherals_metadata_uri=b"") -> None:
        M.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = None
        self._instance_offset = -1
        self.time_boot_ms = time_boot_ms
        self.general_metadata_file_crc = general_metadata_file_crc
        self.peripherals_metadata_file_crc = peripherals_metadata_file_crc
        self._g, self._p = _raw(general_metadata_uri), _raw(peripherals_metadata_uri)
        self.general_metadata_uri, self.peripherals_metadata_uri = _text(self._g), _text(self._p)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        body = self.unpacker.pack(self.time_boot_ms, self.general_metadata_file_crc,
                                  self.peripherals_metadata_file_crc, self._g, self._p)
        return self._pack(mav, self.crc_extra, body, force_mavlink1=force_mavlink1)


def register() -> None:
    M.mavlink_map.setdefault(MSG_ID_COMPONENT_METADATA, ComponentMetadataMessage)
    M.mavlink_map.setdefault(MSG_ID_COMPONENT_INFORMATION, ComponentInformationMessage)


register()
