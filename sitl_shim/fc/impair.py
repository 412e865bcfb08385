"""Link impairment between the shim and its client: loss, jitter, reordering, duplication.

A scenario's ``sim.link`` (:class:`scenario_schema.LinkImpairment`) is applied by the shim to
both directions of its UDP link, so the companion is tested unchanged: datagrams the shim sends
pass :class:`Channel` ``to_client`` before the socket, datagrams it receives pass ``from_client``
after the socket and before the flight controller sees them.

Per datagram, in this order: lost with probability ``loss``; otherwise delayed by a uniform draw
in [0, ``jitter_ms``] (order is kept: a datagram never overtakes an earlier one through jitter
alone); held back with probability ``reorder`` and delivered right after the next datagram of that
direction (whatever becomes of that one); delivered twice with probability ``duplicate``.

Deterministic: the fate of a datagram is a function of the seed, the direction, its MAVLink
content (each frame without its sequence number, CRC and signature, which differ between runs
whenever a wall-clock message such as a heartbeat went before) and how many identical datagrams
preceded it. In lockstep the same scenario and seed thus lose the same datagrams, whatever the
timing of the run. Time is the shim's sim time (lockstep: the FC clock; realtime: it follows the
wall clock), so a delay is released at the first IMU period boundary after it is due.

Pure: no sockets, no clock; the runner calls :meth:`Channel.submit` and :meth:`Channel.due`.
"""

from __future__ import annotations

import hashlib
import random
import struct
from collections import deque
from dataclasses import dataclass, field

from sitl_shim.fc.wire import HIGHRES_IMU, SET_ATTITUDE_TARGET, frame_spans

MSG_HIGHRES_IMU = HIGHRES_IMU.msg_id
MSG_SET_ATTITUDE_TARGET = SET_ATTITUDE_TARGET.msg_id
_OCCURRENCES_MAX = 1 << 16  # identical-content counters kept (cleared when full)


@dataclass
class ChannelStats:
    datagrams: int = 0
    lost: int = 0
    delayed: int = 0  # delivered later than submitted (jitter > 0 or held back for reordering)
    reordered: int = 0
    duplicated: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def content_key(data: bytes) -> bytes:
    """Digest of a datagram's MAVLink content: frames without sequence byte, CRC and signature."""
    h = hashlib.blake2b(digest_size=16)
    for start, size, magic in frame_spans(data):
        f = data[start:start + size]
        if magic == 0xFD and size >= 12:
            plen = f[1]
            h.update(f[1:4])  # len, incompat, compat (skip seq)
            h.update(f[5:10 + plen])  # sys, comp, msgid, payload (skip CRC and signature)
        elif magic == 0xFE and size >= 8:
            plen = f[1]
            h.update(f[1:2])
            h.update(f[3:6 + plen])
        else:
            h.update(f)
        h.update(b"|")
    return h.digest()


def peek_time(data: bytes, msg_id: int) -> int | None:
    """The first payload field of the last frame with id ``msg_id`` in a datagram: HIGHRES_IMU's
    time_usec (u64) or SET_ATTITUDE_TARGET's time_boot_ms (u32); None if there is none."""
    found = None
    for start, size, magic in frame_spans(data):
        if magic == 0xFD and size >= 12:
            mid = data[start + 7] | (data[start + 8] << 8) | (data[start + 9] << 16)
            payload = data[start + 10:start + 10 + data[start + 1]]
        elif magic == 0xFE and size >= 8:
            mid = data[start + 5]
            payload = data[start + 6:start + 6 + data[start + 1]]
        else:
            continue
        if mid != msg_id:
            continue
        width = 8 if msg_id == MSG_HIGHRES_IMU else 4
        payload = payload[:width].ljust(width, b"\0")  # MAVLink 2 truncates trailing zeros
        found = struct.unpack("<Q" if width == 8 else "<I", payload)[0]
    return found


@dataclass
class Channel:
    """One direction of the link. ``submit(data, t_s)`` then ``due(t_s)`` gives what the wire carries."""

    loss: float
    jitter_s: float
    reorder: float
    duplicate: float
    seed: int
    direction: str
    stats: ChannelStats = field(default_factory=ChannelStats)

    def __post_init__(self) -> None:
        self._queue: deque[tuple[float, bytes]] = deque()  # (release sim time, datagram), in order
        self._held: list[bytes] = []  # held back for reordering
        self._occurrences: dict[bytes, int] = {}
        self._last_release_s = -1.0

    @property
    def active(self) -> bool:
        return bool(self.loss or self.jitter_s or self.reorder or self.duplicate)

    def _rng(self, data: bytes) -> random.Random:
        key = content_key(data)
        n = self._occurrences.get(key, 0)
        if len(self._occurrences) >= _OCCURRENCES_MAX:
            self._occurrences.clear()
        self._occurrences[key] = n + 1
        digest = hashlib.blake2b(key + struct.pack("<qI", self.seed, n) + self.direction.encode(),
                                 digest_size=8).digest()
        return random.Random(int.from_bytes(digest, "little"))

    def submit(self, data: bytes, t_s: float) -> bool:
        """Take a datagram at sim time ``t_s``. True if it is on the wire at once (not lost, not
        delayed, not held back): it is then in the next :meth:`due` of the same ``t_s``."""
        self.stats.datagrams += 1
        rng = self._rng(data)
        u_loss, u_delay, u_reorder, u_dup = rng.random(), rng.random(), rng.random(), rng.random()
        held, self._held = self._held, []
        if u_loss < self.loss:
            self.stats.lost += 1
            self._enqueue(held, t_s)  # what was held back for this one goes now
            return False
        copies = [data, data] if u_dup < self.duplicate else [data]
        if len(copies) == 2:
            self.stats.duplicated += 1
        if u_reorder < self.reorder and not held:
            self.stats.reordered += 1
            self.stats.delayed += 1
            self._held = copies
            return False
        release_s = max(t_s + u_delay * self.jitter_s, self._last_release_s)
        self._enqueue(copies + held, release_s)
        on_time = release_s <= t_s
        if not on_time:
            self.stats.delayed += 1
        return on_time

    def _enqueue(self, items: list[bytes], release_s: float) -> None:
        for d in items:
            self._queue.append((release_s, d))
        if items:
            self._last_release_s = release_s

    def due(self, t_s: float) -> list[bytes]:
        """Datagrams whose time has come at sim time ``t_s``, in wire order."""
        out = []
        q = self._queue
        while q and q[0][0] <= t_s:
            out.append(q.popleft()[1])
        return out

    def pending(self) -> int:
        return len(self._queue) + len(self._held)


def channels(link, seed: int) -> tuple[Channel, Channel] | None:
    """(to_client, from_client) for a scenario's ``sim.link``, or None when it impairs nothing.
    ``link.seed`` None: the run's seed."""
    if link is None:
        return None
    s = seed if link.seed is None else link.seed
    pair = tuple(Channel(link.loss, link.jitter_ms * 1e-3, link.reorder, link.duplicate, s, d)
                 for d in ("to_client", "from_client"))
    return pair if pair[0].active else None
