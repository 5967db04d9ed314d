"""Files through the real MAVSDK (native 4.x binding): MAVLink FTP (list, download, compare), component metadata
and log download (LogFiles) over UDP on loopback, against `sitl run`."""

from __future__ import annotations

import asyncio
import json
import os
import time
from pathlib import Path

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.component_metadata import ComponentMetadataAsync, MetadataType
from mavsdk.asyncio.plugins.ftp import FtpAsync
from mavsdk.asyncio.plugins.log_files import LogFilesAsync
from vehicle_fixtures import vehicle_starter

from autopilot.params import PARAM_TABLE, ParamStore
from sitl.mavlink.param_pack import unpack_params

OLD_LOG = b"an earlier flight's log " * 700  # 16.8 kB: several LOG_DATA bursts


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


async def _system(m: Mavsdk, url: str):
    await m.add_any_connection(url)
    system = await m.first_autopilot(timeout_s=15.0)
    assert system is not None
    return system


def test_ftp_metadata_and_log_download(vehicles, tmp_path):
    old = tmp_path / "earlier.mcap"
    old.write_bytes(OLD_LOG)
    os.utime(old, (time.time() - 3600, time.time() - 3600))  # the oldest log: entry 0
    v = vehicles(speed=10.0)
    down = tmp_path / "down"
    down.mkdir()

    async def main():
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as m:
            system = await _system(m, v.mavsdk_url)
            ftp = FtpAsync(system)
            root = {e.name: e for e in (await ftp.list_directory("/")).entries}
            assert {"@PARAM", "etc", "fs"} <= set(root), root
            assert root["etc"].entry_type == root["etc"].EntryType.DIRECTORY
            logs = {e.name: e for e in (await ftp.list_directory("/fs/microsd/log")).entries}
            assert "earlier.mcap" in logs and v.log_path.name in logs
            assert logs["earlier.mcap"].size_bytes == len(OLD_LOG)
            with pytest.raises(Exception, match="(?i)not.?found|does not exist|FILE_DOES_NOT_EXIST"):
                await ftp.list_directory("/no/such/dir")
            async for _ in ftp.download("@PARAM/param.pck", str(down), False):
                pass
            values = unpack_params((down / "param.pck").read_bytes())
            assert list(values) == [p.name for p in PARAM_TABLE]
            assert values["SYS_AUTOSTART"] == ParamStore()["SYS_AUTOSTART"]
            assert await ftp.are_files_identical(str(down / "param.pck"), "@PARAM/param.pck")
            # component metadata: COMPONENT_METADATA -> general.json -> parameter metadata, all over FTP
            cm = ComponentMetadataAsync(system)
            updates = cm.subscribe_metadata_available()
            await cm.request_autopilot_component()

            async def parameter_update():
                async for u in updates:
                    if u.type == MetadataType.PARAMETER:
                        return u

            md = await asyncio.wait_for(parameter_update(), 30.0)
            names = {p["name"] for p in json.loads(md.json_metadata)["parameters"]}
            assert names == {p.name for p in PARAM_TABLE}
            # log download
            lf = LogFilesAsync(system)
            entries = await lf.get_entries()
            assert len(entries) == 2 and entries[0].size_bytes == len(OLD_LOG)
            path = down / "log0.mcap"
            async for _ in lf.download_log_file(entries[0], str(path)):
                pass
            assert path.read_bytes() == OLD_LOG

    asyncio.run(asyncio.wait_for(main(), 120.0))
    assert Path(v.log_path).exists()
