"""The shim's own MAVLink 2 framing, apart from the companion's codec on purpose.

The shim checks the companion; if both packed and parsed MAVLink through one module, a
field-order or CRC-extra error would cancel out. Here:

- messages of pymavlink's ``common`` dialect are packed by pymavlink's generated classes
  (:func:`pack`) or, for the hot ones (once per IMU sample), by :meth:`Link.fast` from their
  wire-order values with ``struct`` and pymavlink's own CRC-16/MCRF4XX;
- ESC_INFO (290) and ESC_STATUS (291), which pymavlink 2.4.50's bundled dialects
  (common, development, ardupilotmega, all) lack, are defined here from upstream
  ``message_definitions/v1.0/common.xml``: fields sorted by type size (MAVLink's wire
  order), CRC extra from the XML (ESC_INFO 251, ESC_STATUS 10);
- incoming frames are split and the one hot incoming message (SET_ATTITUDE_TARGET) is
  unpacked here after a CRC check; anything else goes to pymavlink's parser;
- MAVLink 2 signing (:class:`Signing`): the shim's own signature check and signing of the frames it
  packs itself; frames pymavlink packs are signed by pymavlink's generated code with the
  timestamp from :class:`Signing`.

MAVLink 2 is forced before pymavlink is imported (``MAVLINK20=1``).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import struct
import time
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

try:  # pymavlink's own fast CRC (its dependency fastcrc), else its pure-Python x25crc
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except Exception:  # pragma: no cover
    _mcrf4xx = None

_V2_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def crc16(data: bytes) -> int:
    """MAVLink's CRC-16/MCRF4XX (X.25) of ``data``."""
    if _mcrf4xx is not None:
        return _mcrf4xx(data, 0xFFFF)
    return mavlink.x25crc(data).crc


class WireMessage:
    """A message type the shim packs from wire-order values: id, CRC extra, struct layout."""

    __slots__ = ("msg_id", "crc_extra", "layout", "name")

    def __init__(self, name: str, msg_id: int, crc_extra: int, layout: str) -> None:
        self.name, self.msg_id, self.crc_extra, self.layout = name, msg_id, crc_extra, struct.Struct(layout)

    @classmethod
    def of(cls, pymavlink_class: Any) -> "WireMessage":
        """The wire description of one of pymavlink's generated message classes."""
        return cls(pymavlink_class.msgname, pymavlink_class.id, pymavlink_class.crc_extra,
                   pymavlink_class.unpacker.format)


# upstream common.xml: ESC_INFO fields index u8, time_usec u64, counter u16, count u8,
# connection_type u8, info u8, failure_flags u16[4], error_count u32[4], temperature i16[4];
# wire order (by type size, stable): time_usec, error_count[4], counter, failure_flags[4],
# temperature[4], index, count, connection_type, info
ESC_INFO = WireMessage("ESC_INFO", 290, 251, "<Q4IH4H4hBBBB")
# ESC_STATUS: index u8, time_usec u64, rpm i32[4], voltage f32[4], current f32[4];
# wire order: time_usec, rpm[4], voltage[4], current[4], index
ESC_STATUS = WireMessage("ESC_STATUS", 291, 10, "<Q4i4f4fB")

SET_ATTITUDE_TARGET = WireMessage.of(mavlink.MAVLink_set_attitude_target_message)
ATTITUDE = WireMessage.of(mavlink.MAVLink_attitude_message)
ATTITUDE_QUATERNION = WireMessage.of(mavlink.MAVLink_attitude_quaternion_message)
LOCAL_POSITION_NED = WireMessage.of(mavlink.MAVLink_local_position_ned_message)
GLOBAL_POSITION_INT = WireMessage.of(mavlink.MAVLink_global_position_int_message)
HIGHRES_IMU = WireMessage.of(mavlink.MAVLink_highres_imu_message)
TIMESYNC = WireMessage.of(mavlink.MAVLink_timesync_message)
ESTIMATOR_STATUS = WireMessage.of(mavlink.MAVLink_estimator_status_message)
HOME_POSITION = WireMessage.of(mavlink.MAVLink_home_position_message)


# ------------------------------------------------------------------ MAVLink 2 signing
# https://mavlink.io/en/guide/message_signing.html

KEY_LEN = 32
SIGNED = 0x01  # incompat_flags bit
SIG_BLOCK = 13  # link id, 48-bit timestamp, 48-bit signature
EPOCH_2015_UNIX_S = 1420070400
ONE_MINUTE_10US = 6_000_000


class KeyFileError(ValueError):
    """A signing key file the shim cannot use (the message names the file)."""


def read_key_file(path: str | Path) -> bytes:
    """32 raw bytes, or 64 hex characters with optional surrounding whitespace; not all zeros."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise KeyFileError(f"{p}: cannot read signing key: {e.strerror or e}") from None
    key = raw
    if len(raw) != KEY_LEN:
        hex_text = raw.strip()
        key = b""
        if len(hex_text) == 2 * KEY_LEN:
            try:
                key = bytes.fromhex(hex_text.decode("ascii"))
            except (UnicodeDecodeError, ValueError):
                key = b""
        if len(key) != KEY_LEN:
            raise KeyFileError(f"{p}: not a MAVLink signing key: expected 32 raw bytes or 64 hex characters, "
                               f"got {len(raw)} bytes")
    if key == bytes(KEY_LEN):
        raise KeyFileError(f"{p}: signing key is all zeros (that disables signing)")
    return key


class Signing:
    """Signing state of the shim's link: ``key``, ``link_id``, the local timestamp (10 us since
    2015-01-01 UTC, at least the wall clock, strictly increasing, raised to any newer accepted
    one) and the last accepted timestamp per (system, component, link id) stream.

    :meth:`verify` gives None for an accepted frame or the reason for dropping it: ``unsigned``,
    ``malformed``, ``bad_signature`` (checked before any timestamp is trusted), ``replay`` (not
    newer than the stream's last), ``stale`` (more than a minute behind the local timestamp).
    Counted in ``dropped`` {reason: n}."""

    def __init__(self, key: bytes, link_id: int = 0, clock=time.time) -> None:
        if len(key) != KEY_LEN:
            raise ValueError("signing key must be 32 bytes")
        self.key, self.link_id, self._clock = bytes(key), link_id & 0xFF, clock
        self.local_ts = 0
        self.last_ts: dict[tuple[int, int, int], int] = {}
        self.dropped: dict[str, int] = {}
        self.accepted = 0

    def _clock_ts(self) -> int:
        return int((self._clock() - EPOCH_2015_UNIX_S) * 100_000)

    def next_ts(self) -> int:
        self.local_ts = max(self.local_ts + 1, self._clock_ts())
        return self.local_ts

    def sign(self, unsigned_body: bytes) -> bytes:
        """Append the signature block to a frame whose header already has the SIGNED flag."""
        block = struct.pack("<BQ", self.link_id, self.next_ts())[:7]
        digest = hashlib.sha256(self.key + unsigned_body + block).digest()
        return unsigned_body + block + digest[:6]

    def verify(self, frame: bytes) -> str | None:
        reason = self._reason(frame)
        if reason is None:
            self.accepted += 1
        else:
            self.dropped[reason] = self.dropped.get(reason, 0) + 1
        return reason

    def _reason(self, frame: bytes) -> str | None:
        if len(frame) < 10 or frame[0] != 0xFD or not frame[2] & SIGNED:
            return "unsigned"
        if len(frame) != 12 + frame[1] + SIG_BLOCK:
            return "malformed"
        expect = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(expect, frame[-6:]):
            return "bad_signature"
        ts = int.from_bytes(frame[-12:-6], "little")
        stream = (frame[5], frame[6], frame[-13])
        prev = self.last_ts.get(stream)
        if prev is not None and ts <= prev:
            return "replay"
        if ts < max(self.local_ts, self._clock_ts()) - ONE_MINUTE_10US:
            return "stale"
        self.last_ts[stream] = ts
        self.local_ts = max(self.local_ts, ts)
        return None


class Link:
    """Outgoing side of one MAVLink 2 link: system/component id and sequence number.

    ``mav`` is a pymavlink ``MAVLink`` object (its ``*_encode`` methods build messages);
    every packet, fast or not, takes the next sequence number. With ``signing`` every packet is
    signed (:meth:`fast` here, :meth:`pack` by pymavlink with the timestamp from ``signing``).
    """

    def __init__(self, system_id: int, component_id: int, signing: Signing | None = None) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.signing = signing
        if signing is not None:
            self.mav.signing.secret_key = signing.key
            self.mav.signing.link_id = signing.link_id
            self.mav.signing.sign_outgoing = True

    def pack(self, msg: Any) -> bytes:
        """Bytes of a pymavlink message (pymavlink only advances ``seq`` in ``send``)."""
        mav = self.mav
        if self.signing is not None:
            mav.signing.timestamp = self.signing.next_ts()
        b = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return b

    def fast(self, wm: WireMessage, *wire_values: Any) -> bytes:
        """MAVLink 2 packet of ``wm`` from its field values in wire order (arrays flattened), with
        MAVLink 2's trailing-zero payload truncation; signed when the link signs."""
        mav = self.mav
        payload = wm.layout.pack(*wire_values)
        plen = len(payload)
        while plen > 1 and payload[plen - 1] == 0:
            plen -= 1
        mid = wm.msg_id
        signing = self.signing
        body = _V2_HEADER.pack(0xFD, plen, SIGNED if signing is not None else 0, 0, mav.seq, mav.srcSystem,
                               mav.srcComponent, mid & 0xFFFF, mid >> 16)
        body += payload[:plen]
        crc = crc16(body[1:] + bytes((wm.crc_extra,)))
        mav.seq = (mav.seq + 1) % 256
        if signing is not None:
            return signing.sign(body + _CRC.pack(crc))
        return body + _CRC.pack(crc)


def frame_spans(data: bytes):
    """(start, size, magic) of each MAVLink frame of a datagram by its framing (v2 0xFD with optional
    13-byte signature, v1 0xFE); bytes that start no frame are one last span with magic None. A
    frame cut short by the datagram's end is a span up to it."""
    i, n = 0, len(data)
    while i < n:
        magic = data[i]
        if magic == 0xFD and i + 3 <= n:
            size = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
        elif magic == 0xFE and i + 2 <= n:
            size = 8 + data[i + 1]
        else:
            yield i, n - i, None
            return
        yield i, min(size, n - i), magic
        i += size


def split_frames(data: bytes) -> list[bytes]:
    """A datagram cut into MAVLink frames (:func:`frame_spans`); bytes that start no frame are kept
    as one trailing chunk."""
    return [data[i:i + size] for i, size, _ in frame_spans(data)]


def frame_id(frame: bytes, signed_ok: bool = False) -> int | None:
    """Message id of a MAVLink 2 frame; None for MAVLink 1 or short frames, and for signed ones
    unless ``signed_ok`` (the caller has verified the signature)."""
    if len(frame) < 12 or frame[0] != 0xFD or (frame[2] & SIGNED and not signed_ok):
        return None
    return frame[7] | (frame[8] << 8) | (frame[9] << 16)


def unpack_frame(frame: bytes, wm: WireMessage) -> tuple | None:
    """Wire-order values of a MAVLink 2 frame of ``wm`` (id, and signature if signed, checked by the
    caller), or None if its length or CRC is wrong. Truncated trailing zeros are restored."""
    plen = frame[1]
    if len(frame) != 12 + plen + (SIG_BLOCK if frame[2] & SIGNED else 0):
        return None
    if crc16(frame[1:10 + plen] + bytes((wm.crc_extra,))) != frame[10 + plen] | (frame[11 + plen] << 8):
        return None
    payload = frame[10:10 + plen]
    size = wm.layout.size
    if plen < size:
        payload += bytes(size - plen)
    elif plen > size:
        payload = payload[:size]
    return wm.layout.unpack_from(payload)
