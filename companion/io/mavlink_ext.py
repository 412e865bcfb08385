"""ESC_INFO (290) and ESC_STATUS (291) for pymavlink's MAVLink 2 ``common`` dialect.

Both messages are in upstream mavlink ``common.xml`` and PX4 streams them, but the
``common`` dialect bundled with pymavlink 2.4.x lacks them. This module adds them to the
dialect's decode map with the wire layout and CRC extra that pymavlink's own
``mavparse`` computes from the upstream definitions (checked in tests/test_codec.py:
ESC_INFO crc_extra 251, 46 bytes; ESC_STATUS crc_extra 10, 57 bytes), so they interoperate
with PX4, MAVSDK and QGroundControl. Importing it is idempotent.
"""

from __future__ import annotations

import os
import struct
from typing import Sequence

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MAVLINK_MSG_ID_ESC_INFO = 290
MAVLINK_MSG_ID_ESC_STATUS = 291


class MAVLink_esc_info_message(mavlink.MAVLink_message):
    """ESC information for lower rate streaming (about 1 Hz)."""

    id = MAVLINK_MSG_ID_ESC_INFO
    msgname = "ESC_INFO"
    fieldnames = ["index", "time_usec", "counter", "count", "connection_type", "info",
                  "failure_flags", "error_count", "temperature"]
    ordered_fieldnames = ["time_usec", "error_count", "counter", "failure_flags", "temperature",
                          "index", "count", "connection_type", "info"]
    fieldtypes = ["uint8_t", "uint64_t", "uint16_t", "uint8_t", "uint8_t", "uint8_t",
                  "uint16_t", "uint32_t", "int16_t"]
    fielddisplays_by_name: dict[str, str] = {"info": "bitmask", "failure_flags": "bitmask"}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {"time_usec": "us", "temperature": "cdegC"}
    native_format = bytearray(b"<QIHHhBBBB")
    orders = [5, 0, 2, 6, 7, 8, 3, 1, 4]
    lengths = [1, 4, 1, 4, 4, 1, 1, 1, 1]
    array_lengths = [0, 4, 0, 4, 4, 0, 0, 0, 0]
    crc_extra = 251
    unpacker = struct.Struct("<Q4IH4H4hBBBB")
    instance_field = "index"
    instance_offset = 42

    def __init__(self, index: int, time_usec: int, counter: int, count: int, connection_type: int,
                 info: int, failure_flags: Sequence[int], error_count: Sequence[int],
                 temperature: Sequence[int]):
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.index = index
        self.time_usec = time_usec
        self.counter = counter
        self.count = count
        self.connection_type = connection_type
        self.info = info
        self.failure_flags = failure_flags
        self.error_count = error_count
        self.temperature = temperature

    def pack(self, mav: mavlink.MAVLink, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self.crc_extra, self.unpacker.pack(
            self.time_usec, *self.error_count, self.counter, *self.failure_flags, *self.temperature,
            self.index, self.count, self.connection_type, self.info), force_mavlink1=force_mavlink1)


class MAVLink_esc_status_message(mavlink.MAVLink_message):
    """ESC information for higher rate streaming: rpm, voltage, current of four ESCs."""

    id = MAVLINK_MSG_ID_ESC_STATUS
    msgname = "ESC_STATUS"
    fieldnames = ["index", "time_usec", "rpm", "voltage", "current"]
    ordered_fieldnames = ["time_usec", "rpm", "voltage", "current", "index"]
    fieldtypes = ["uint8_t", "uint64_t", "int32_t", "float", "float"]
    fielddisplays_by_name: dict[str, str] = {}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {"time_usec": "us", "rpm": "rpm", "voltage": "V", "current": "A"}
    native_format = bytearray(b"<QiffB")
    orders = [4, 0, 1, 2, 3]
    lengths = [1, 4, 4, 4, 1]
    array_lengths = [0, 4, 4, 4, 0]
    crc_extra = 10
    unpacker = struct.Struct("<Q4i4f4fB")
    instance_field = "index"
    instance_offset = 56

    def __init__(self, index: int, time_usec: int, rpm: Sequence[int], voltage: Sequence[float],
                 current: Sequence[float]):
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.index = index
        self.time_usec = time_usec
        self.rpm = rpm
        self.voltage = voltage
        self.current = current

    def pack(self, mav: mavlink.MAVLink, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self.crc_extra, self.unpacker.pack(
            self.time_usec, *self.rpm, *self.voltage, *self.current, self.index),
            force_mavlink1=force_mavlink1)


mavlink.mavlink_map.setdefault(MAVLINK_MSG_ID_ESC_INFO, MAVLink_esc_info_message)
mavlink.mavlink_map.setdefault(MAVLINK_MSG_ID_ESC_STATUS, MAVLink_esc_status_message)
mavlink.MAVLINK_MSG_ID_ESC_INFO = MAVLINK_MSG_ID_ESC_INFO
mavlink.MAVLINK_MSG_ID_ESC_STATUS = MAVLINK_MSG_ID_ESC_STATUS
mavlink.MAVLink_esc_info_message = MAVLink_esc_info_message
mavlink.MAVLink_esc_status_message = MAVLink_esc_status_message
