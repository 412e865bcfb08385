"""MAVLink 2 framing without pymavlink's message objects: the hot messages' fast path.

Part of the codec (:mod:`companion.io.codec` re-exports every name here). :func:`split_packets`
splits a datagram by its framing; :func:`_fast_decode` turns a HIGHRES_IMU, ATTITUDE_QUATERNION,
LOCAL_POSITION_NED or ESC_STATUS frame into typed telemetry with the same conversions as
:func:`companion.io.decoding.decode`; :func:`fast_pack` packs a message from its wire-order values.
Anything unusual (MAVLink 1, a bad CRC, another message) returns None and the caller falls back to
pymavlink.
"""

from __future__ import annotations

import struct
from typing import Any

from companion.io.decoding import MSEC_TO_S, MAVLink_esc_status_message, esc_msg, imu_msg, mavlink
from companion.io.signing import MAVLINK_IFLAG_SIGNED, SIGNATURE_LEN, MavlinkSigning
from companion.types import AttitudeMsg, PositionMsg, Telemetry


def split_packets(data: bytes) -> list[bytes]:
    """Split a datagram into MAVLink packets by their framing (v1 0xFE, v2 0xFD incl. signature).

    Bytes that do not start a packet are kept as one trailing chunk so nothing is lost.
    """
    out: list[bytes] = []
    i, n = 0, len(data)
    while i < n:
        magic = data[i]
        if magic == 0xFD and i + 3 <= n:
            size = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
        elif magic == 0xFE and i + 2 <= n:
            size = 8 + data[i + 1]
        else:
            out.append(data[i:])
            break
        out.append(data[i:i + size])
        i += size
    return out


try:
    from fastcrc.crc16 import mcrf4xx as _crc16  # what pymavlink itself uses when present
except Exception:  # pragma: no cover - fastcrc is a pymavlink dependency
    _crc16 = None


def _imu(v: tuple) -> Telemetry:
    return imu_msg(v[0], (v[1], v[2], v[3]), (v[4], v[5], v[6]))


def _att(v: tuple) -> Telemetry:
    return AttitudeMsg(v[0] * MSEC_TO_S, (v[1], v[2], v[3], v[4]), (v[5], v[6], v[7]))


def _pos(v: tuple) -> Telemetry:
    return PositionMsg(v[0] * MSEC_TO_S, (v[1], v[2], v[3]), (v[4], v[5], v[6]))


def _esc(v: tuple) -> Telemetry:
    return esc_msg(v[0], v[13], (v[1], v[2], v[3], v[4]))


# msg id -> (wire struct incl. extensions, crc_extra, builder from the unpacked wire-order tuple)
_FAST: dict[int, tuple[Any, int, Any]] = {
    cls.id: (cls.unpacker, cls.crc_extra, build)
    for cls, build in ((mavlink.MAVLink_highres_imu_message, _imu),
                       (mavlink.MAVLink_attitude_quaternion_message, _att),
                       (mavlink.MAVLink_local_position_ned_message, _pos),
                       (MAVLink_esc_status_message, _esc))
}


def frame_msg_id(frame: bytes) -> int | None:
    """Message id of an unsigned MAVLink 2 frame (None for MAVLink 1, signed or short frames)."""
    if len(frame) < 12 or frame[0] != 0xFD or frame[2] & 0x01:
        return None
    return frame[7] | (frame[8] << 8) | (frame[9] << 16)


def fast_unpack(frame: bytes, unpacker: Any, crc_extra: int, signed: bool = False) -> tuple | None:
    """Wire-order field values of one MAVLink 2 frame, CRC-checked; None if the length or CRC is
    wrong. The caller has checked the message id (:func:`frame_msg_id`) and, for a ``signed`` frame
    (13-byte signature block after the CRC), the signature."""
    plen = frame[1]
    if len(frame) != 12 + plen + (SIGNATURE_LEN if signed else 0) or _crc16 is None:
        return None
    crc = _crc16(frame[1:10 + plen] + bytes((crc_extra,)), 0xFFFF)
    if crc != frame[10 + plen] | (frame[11 + plen] << 8):
        return None
    payload = frame[10:10 + plen]
    size = unpacker.size
    if plen < size:  # MAVLink 2 drops trailing zero bytes
        payload += bytes(size - plen)
    return unpacker.unpack_from(payload)


def _fast_decode(frame: bytes, signed_ok: bool = False) -> Telemetry | None:
    """Typed message from one frame of a hot message type; None otherwise (other types,
    MAVLink 1, signed unless ``signed_ok`` (its signature checked by the caller), bad length or bad
    CRC: the caller falls back to pymavlink)."""
    if len(frame) < 12 or frame[0] != 0xFD:
        return None
    signed = frame[2] & MAVLINK_IFLAG_SIGNED
    if signed and not signed_ok:
        return None
    spec = _FAST.get(frame[7] | (frame[8] << 8) | (frame[9] << 16))
    if spec is None:
        return None
    unpacker, crc_extra, build = spec
    values = fast_unpack(frame, unpacker, crc_extra, signed)
    return build(values) if values is not None else None


_V2_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def pack(mav: Any, msg: Any) -> bytes:
    """Bytes of a pymavlink message on link ``mav``, advancing its sequence number (pymavlink only
    advances it in ``MAVLink.send``, which a byte-moving link does not use)."""
    b = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return b


def fast_pack(mav: Any, cls: Any, *wire_values: Any, signing: MavlinkSigning | None = None) -> bytes:
    """MAVLink 2 packet of message class ``cls`` from its field values in wire order
    (``cls.ordered_fieldnames``, arrays flattened), as pymavlink would pack it but without
    building a message object; signed by ``signing`` if given. A pymavlink link set up to sign by
    itself (``mav.signing.sign_outgoing``, no ``signing``) goes through pymavlink."""
    payload = cls.unpacker.pack(*wire_values)
    if signing is None and mav.signing.sign_outgoing:
        return pack(mav, cls(*_wire_to_fields(cls, wire_values)))
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:  # MAVLink 2 payload truncation
        plen -= 1
    mid = cls.id
    iflags = MAVLINK_IFLAG_SIGNED if signing is not None else 0
    body = _V2_HEADER.pack(0xFD, plen, iflags, 0, mav.seq, mav.srcSystem, mav.srcComponent, mid & 0xFFFF, mid >> 16)
    body += payload[:plen]
    crc = _crc16(body[1:] + bytes((cls.crc_extra,)), 0xFFFF) if _crc16 is not None \
        else mavlink.x25crc(body[1:] + bytes((cls.crc_extra,))).crc
    mav.seq = (mav.seq + 1) % 256
    if signing is not None:
        return signing.sign(body + _CRC.pack(crc))
    return body + _CRC.pack(crc)


def _wire_to_fields(cls: Any, wire_values: tuple) -> list[Any]:
    """Constructor arguments (``cls.fieldnames`` order) from flattened wire-order values."""
    grouped, i = [], 0
    for n in cls.lengths:
        grouped.append(list(wire_values[i:i + n]) if n > 1 else wire_values[i])
        i += n
    return [grouped[o] for o in cls.orders]
