"""MAVLink 2 message signing (https://mavlink.io/en/guide/message_signing.html): the key file, the
companion's signing timestamp, and the check of every incoming frame (link id 0, strictly increasing
10 us timestamps per stream, one-minute staleness; the signature is checked before the timestamp is
trusted). Split out of :mod:`companion.io.codec`, which re-exports every name."""

from __future__ import annotations

import hashlib
import hmac
import time
from pathlib import Path
from typing import Callable


MAVLINK_IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13  # link id (1) + timestamp (6) + signature (6)
SIGNING_KEY_LEN = 32
SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z: signing timestamps count 10 us units from here
SIGNING_MAX_AGE_10US = 6_000_000  # one minute: a timestamp older than the local one by more is refused
# signature drop reasons (counters in link_stats)
SIG_UNSIGNED = "unsigned"  # MAVLink 2 frame without the signature flag, a MAVLink 1 frame, or bytes that start no frame
SIG_MALFORMED = "malformed"  # signed flag set but the frame's length does not match
SIG_BAD = "bad_signature"  # wrong key or altered frame
SIG_REPLAY = "replay"  # timestamp not newer than the last accepted on its (system, component, link) stream
SIG_STALE = "stale"  # timestamp more than a minute older than the local signing timestamp


class SigningKeyError(ValueError):
    """A signing key file that cannot be used; the message names the file and the reason."""


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte MAVLink signing key in ``path``: exactly 32 raw bytes, or 64 hexadecimal characters
    (surrounding whitespace, e.g. a trailing newline, ignored). All zeros is refused (SETUP_SIGNING
    with a zero key disables signing on the autopilot)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise SigningKeyError(f"{p}: cannot read signing key: {e.strerror or e}") from None
    if len(data) == SIGNING_KEY_LEN:
        key = data
    else:
        text = data.strip()
        try:
            key = bytes.fromhex(text.decode("ascii")) if len(text) == 2 * SIGNING_KEY_LEN else b""
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != SIGNING_KEY_LEN:
            raise SigningKeyError(f"{p}: not a MAVLink signing key: expected 32 raw bytes or 64 hex characters, "
                                  f"got {len(data)} bytes")
    if not any(key):
        raise SigningKeyError(f"{p}: signing key is all zeros (that disables signing)")
    return key


def signing_time_now(clock: Callable[[], float] = time.time) -> int:
    """The signing timestamp of the wall clock: 10 us units since 2015-01-01 UTC."""
    return int((clock() - SIGNING_EPOCH_UNIX_S) * 1e5)


class MavlinkSigning:
    """MAVLink 2 message signing on one link (https://mavlink.io/en/guide/message_signing.html).

    Outgoing: every frame gets ``link_id``, a 48-bit timestamp and the first 6 bytes of
    SHA-256(key + frame + link id + timestamp); the timestamp is the wall clock (10 us units since
    2015-01-01) but always at least one more than the last one sent or accepted, so it strictly
    increases on this link. Incoming (:meth:`check`): a frame is accepted only if it is signed, its
    signature matches, its timestamp is newer than the last accepted on its (system, component,
    link id) stream and not more than a minute older than the local timestamp. The signature is
    checked *before* the stream's timestamp is touched, so a forged frame cannot advance it. An
    accepted timestamp newer than the local one becomes the local one (spec). Unsigned frames are
    never accepted. Counters: ``accepted``, ``rejected`` {reason: count}."""

    __slots__ = ("key", "link_id", "timestamp", "streams", "accepted", "rejected", "_clock")

    def __init__(self, key: bytes, link_id: int = 0, clock: Callable[[], float] = time.time) -> None:
        if len(key) != SIGNING_KEY_LEN:
            raise ValueError(f"a MAVLink signing key has {SIGNING_KEY_LEN} bytes, not {len(key)}")
        self.key = bytes(key)
        self.link_id = int(link_id) & 0xFF
        self._clock = clock
        self.timestamp = 0  # newest timestamp sent or accepted (10 us units since 2015)
        self.streams: dict[tuple[int, int, int], int] = {}  # (sysid, compid, link id) -> last accepted timestamp
        self.accepted = 0
        self.rejected: dict[str, int] = {}

    def next_timestamp(self) -> int:
        ts = signing_time_now(self._clock)
        if ts <= self.timestamp:
            ts = self.timestamp + 1
        self.timestamp = ts
        return ts

    def sign(self, frame: bytes) -> bytes:
        """``frame`` (header with the signed flag already set, payload, CRC) with its signature block."""
        tail = bytes((self.link_id,)) + self.next_timestamp().to_bytes(6, "little")
        return frame + tail + hashlib.sha256(self.key + frame + tail).digest()[:6]

    def check(self, frame: bytes) -> str | None:
        """None if ``frame`` (one whole frame) is accepted, else the reason it is dropped (counted)."""
        reason = self._verify(frame)
        if reason is None:
            self.accepted += 1
        else:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
        return reason

    def _verify(self, frame: bytes) -> str | None:
        n = len(frame)
        if n < 12 or frame[0] != 0xFD or not frame[2] & MAVLINK_IFLAG_SIGNED:
            return SIG_UNSIGNED
        if n != 12 + frame[1] + SIGNATURE_LEN:
            return SIG_MALFORMED
        if not hmac.compare_digest(hashlib.sha256(self.key + frame[:-6]).digest()[:6], frame[-6:]):
            return SIG_BAD
        ts = int.from_bytes(frame[-12:-6], "little")
        stream = (frame[5], frame[6], frame[-13])
        last = self.streams.get(stream)
        if last is not None and ts <= last:
            return SIG_REPLAY
        local = max(self.timestamp, signing_time_now(self._clock))
        if ts + SIGNING_MAX_AGE_10US < local:
            return SIG_STALE
        self.streams[stream] = ts
        if ts > self.timestamp:
            self.timestamp = ts
        return None
