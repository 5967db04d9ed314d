"""Component metadata (MAVLink component metadata protocol), served over MAVLink FTP.

REQUEST_MESSAGE COMPONENT_METADATA (397) is answered with the `mftp://` URI of general.json and its CRC-32;
COMPONENT_INFORMATION (395, the deprecated form QGroundControl falls back to) carries the same URI and CRC.
general.json lists the metadata types (QGroundControl needs `type`, `uri` and `fileCrc` for each): here the
parameter metadata (type 1), generated from the one parameter table (autopilot.params: name, type, default,
range, unit, description), so QGroundControl shows this vehicle's own descriptions, units and ranges. The CRCs
are zlib CRC-32 of the files' bytes (what PX4's build writes); QGroundControl keys its metadata cache on them.
Files sit under PX4's folder `/etc/extras/` of the FTP tree (sitl/mavlink/ftp_tree.py).
"""

from __future__ import annotations

import json
import zlib

from autopilot.params import INT32, PARAM_TABLE
from sitl.mavlink.commands import FLIGHT_SW_VERSION
from sitl.mavlink.extra_messages import (
    MSG_ID_COMPONENT_INFORMATION,
    MSG_ID_COMPONENT_METADATA,
    ComponentInformationMessage,
    ComponentMetadataMessage,
)

GENERAL_PATH = "etc/extras/component_general.json"
PARAMS_PATH = "etc/extras/parameters.json"
COMP_METADATA_TYPE_GENERAL, COMP_METADATA_TYPE_PARAMETER = 0, 1


def crc32(data: bytes) -> int:
    return zlib.crc32(data) & 0xFFFFFFFF


def _decimals(p) -> int:
    if p.type == INT32:
        return 0
    step = min(abs(p.max - p.min), 1.0)
    return 3 if step < 0.1 or abs(p.default) < 0.1 else 2


def parameter_metadata() -> bytes:
    params = []
    for p in PARAM_TABLE:
        entry = {
            "name": p.name,
            "type": "Int32" if p.type == INT32 else "Float",
            "default": int(p.default) if p.type == INT32 else float(p.default),
            "min": int(p.min) if p.type == INT32 else float(p.min),
            "max": int(p.max) if p.type == INT32 else float(p.max),
            "shortDesc": p.description,
            "longDesc": p.description,
            "group": p.name.split("_", 1)[0],
            "decimalPlaces": _decimals(p),
            "volatile": False,
        }
        if p.unit:
            entry["units"] = p.unit
        params.append(entry)
    return json.dumps({"version": 1, "parameters": params}, indent=1, allow_nan=False).encode()


def general_metadata(params_json: bytes) -> bytes:
    v = FLIGHT_SW_VERSION
    doc = {
        "version": 1,
        "vendorName": "coastal-sitl",
        "modelName": "coastal-sitl quadrotor",
        "firmwareVersion": f"{v >> 24}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}",
        "hardwareVersion": "SITL",
        "metadataTypes": [
            {"type": COMP_METADATA_TYPE_PARAMETER, "uri": "mftp://" + PARAMS_PATH, "fileCrc": crc32(params_json)},
        ],
    }
    return json.dumps(doc, indent=1).encode()


class MetadataService:
    def __init__(self, server, tree) -> None:
        self.s = server
        self.params_json = parameter_metadata()
        self.general_json = general_metadata(self.params_json)
        tree.add_file(GENERAL_PATH, lambda: self.general_json)
        tree.add_file(PARAMS_PATH, lambda: self.params_json)
        server.register_request(MSG_ID_COMPONENT_METADATA, self.component_metadata)
        server.register_request(MSG_ID_COMPONENT_INFORMATION, self.component_information)

    @property
    def general_uri(self) -> bytes:
        return ("mftp://" + GENERAL_PATH).encode()

    def component_metadata(self, cmd) -> list:
        return [ComponentMetadataMessage(self.s.time_boot_ms(), crc32(self.general_json), self.general_uri)]

    def component_information(self, cmd) -> list:
        return [ComponentInformationMessage(self.s.time_boot_ms(), crc32(self.general_json), self.general_uri)]
